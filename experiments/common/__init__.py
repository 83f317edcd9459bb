"""What the experiments share: the argument layer, settings and presets, run folders, real scenes, curves,
tables and figures. Nothing here is imported by the library."""
