"""Alpha fitted on raw counts against alpha fitted on effective counts (each person once per cell), held out."""
