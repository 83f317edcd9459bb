"""Priors on a real lab room no network saw (THÖR3): prior maps over the room, Table I, curves, Fig. 4."""
