"""Tank cascades (:class:`TankCascadeHONU`): liquid levels with overflow, every rate a HONU.

- :mod:`.model`: the class (settings, protocol, files);
- :mod:`.fit`: the free-run fit from several starts (L-M);
- :mod:`.run`: the compiled cascade run.
"""

from agents.models.tanks.model import TankCascadeHONU

__all__ = ["TankCascadeHONU"]
