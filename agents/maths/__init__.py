"""The HONU maths, free of any model class.

Regressor layouts, polynomial features, output maps and compiled free runs: the units and
the mechanisms build on them; nothing here imports a model.
"""
