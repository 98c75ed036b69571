"""Experiments: the main job, matrices (ablation, compare, k-fold), the launcher and export."""
