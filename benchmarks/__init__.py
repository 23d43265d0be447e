"""Speed and scale measurements run by `dwellcam bench` (ratios against in-run baselines)."""
