"""leg_agent: one leg's controllers (the GA's classifier system, Q-learning, an online XCS) behind
one interface (``leg_agent.controller``), what a leg observes, and the leg node."""
