"""Single-agent views of Tennis for Stable-Baselines3 (installed as ``sb3_tennis.wrappers``)."""
