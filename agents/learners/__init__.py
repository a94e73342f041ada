"""How parameters are fitted: online learners (GD, NGD, RLS, Adam) and batch learners."""
