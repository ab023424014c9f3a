# @package baseline
# EmbCLIP (single-objective): uniform fixed reward weights, no weight input to the policy.
name: embclip
