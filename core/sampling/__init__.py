"""GPD-style grasp candidate sampling on the object mesh: cloud, frames, hand, outer, inner, dedupe, sampler."""
