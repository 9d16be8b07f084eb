"""leg_agent: per-leg controllers (classifier system, Q-table) as pure numpy code."""
