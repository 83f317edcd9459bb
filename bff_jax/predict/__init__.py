"""Long-term motion prediction over maps of dynamics: sampled futures (`rollout`) and their scores (`scores`)."""
