"""Offline ground truth (Pontryagin BVPs), the five learning methods, the grid DP solver and evaluation."""
