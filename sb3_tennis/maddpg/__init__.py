from sb3_tennis.maddpg.maddpg import MADDPG, MultiAgentReplayBuffer
from sb3_tennis.maddpg.policies import MADDPGPolicy, MlpPolicy

__all__ = ["MADDPG", "MADDPGPolicy", "MlpPolicy", "MultiAgentReplayBuffer"]
