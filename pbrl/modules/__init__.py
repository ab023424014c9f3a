"""TensorDict modules of the promptable policy (paper Sec. 3.2, Fig. 2).

visual_encoders — frozen CLIP ResNet-50, small CNN, state MLP ("rgb"/"state" → "visual_features")
goal_fusion     — EmbCLIP goal embedding + 1×1 convs ("visual_features", "goal" → "visual_embedding")
weight_encoders — codebook / lookup / raw ("reward_weights" → "weight_embedding")
actor_critic    — GRU core, actor and critic heads, and the factory :func:`make_actor_critic`
simplex         — validity of reward weights on Δ_K
"""

from pbrl.modules.actor_critic import (
    DEFAULT_MODEL_CONFIG,
    PromptableActorCritic,
    make_actor_critic,
    resolve_model_config,
)
from pbrl.modules.goal_fusion import EmbCLIPGoalFusion, VectorGoalFusion
from pbrl.modules.simplex import check_reward_weights
from pbrl.modules.visual_encoders import (
    VISUAL_ENCODERS,
    ClipResNet50,
    SmallCNN,
    StateMLP,
    load_clip_resnet50_weights,
    make_visual_encoder,
)
from pbrl.modules.weight_encoders import (
    WEIGHT_ENCODERS,
    CodebookWeightEncoder,
    LookupWeightEncoder,
    RawWeightEncoder,
    make_weight_encoder,
)

__all__ = [
    "DEFAULT_MODEL_CONFIG",
    "VISUAL_ENCODERS",
    "WEIGHT_ENCODERS",
    "ClipResNet50",
    "CodebookWeightEncoder",
    "EmbCLIPGoalFusion",
    "LookupWeightEncoder",
    "PromptableActorCritic",
    "RawWeightEncoder",
    "SmallCNN",
    "StateMLP",
    "VectorGoalFusion",
    "check_reward_weights",
    "load_clip_resnet50_weights",
    "make_actor_critic",
    "make_visual_encoder",
    "make_weight_encoder",
    "resolve_model_config",
]
