"""The prior network: FC-DenseNet, occupancy windows, augmentation, training, checkpoints and inference."""
