"""How real is the corpus? Upper bound and people the floor field needs, for corpus buildings and real scenes."""
