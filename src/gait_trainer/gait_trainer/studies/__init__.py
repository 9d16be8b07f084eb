"""Multi-seed studies: the GA study, the online (Q, LCS) study, their seed lists and pictures."""
