"""The CLiFF-map side numbers, measured: the shared reference point, the XML's west part, a round trip."""
