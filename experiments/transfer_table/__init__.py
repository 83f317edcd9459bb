"""One transfer table on buildings no network saw: the simulated library, THÖR3, eth, hotel, ATC, corpus tests."""
