# @package baseline
# Promptable Behaviors: one policy, w drawn per episode and given to the policy.
name: promptable
