"""The experiments of the paper and of the work after it: one folder each, all run by `experiments.common.cli`.

`python -m experiments.<name> [--preset P] [--set field=value ...] [--workdir DIR]`;
`--help` lists an experiment's presets and every field of its configuration.
"""
