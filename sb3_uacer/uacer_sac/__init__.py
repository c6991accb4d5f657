from sb3_uacer.uacer_sac.policies import CnnPolicy, EnsembleCritic, MlpPolicy, MultiInputPolicy, UACERPolicy
from sb3_uacer.uacer_sac.uacer_sac import UACERSAC

__all__ = ["UACERSAC", "CnnPolicy", "EnsembleCritic", "MlpPolicy", "MultiInputPolicy", "UACERPolicy"]
