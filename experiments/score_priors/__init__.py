"""Score a prior set at n = 0 on the unseen real scenes (THÖR3, eth, hotel) and record it with the set."""
