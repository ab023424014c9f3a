# The five ObjectNav scenarios of the paper (Introduction; Supplementary B.2 "List of Scenarios").
#
# description: the paper's scenario text (Supp. B.2), verbatim.
# instruction: the paper's test instruction for that scenario (Supp. B.3, "The test instructions").
# expert_weights: OURS, NOT THE PAPER'S. The paper's experts' weights are not published (neither in
#   the paper nor in the authors' release). We wrote them from the scenario text with the rule the
#   paper's own in-context examples follow (Supp. B.3): the objective(s) the scenario stresses get
#   0.35-0.6, a secondary objective 0.1-0.3, the others share what is left; every weight is > 0
#   and they sum to 1. Swap in real expert weights when available; the benchmark reads this file.
#
# Objective order (K = 5), the order of the sub_rewards vector everywhere in pbrl:
objectives: [time_efficiency, path_efficiency, house_exploration, object_exploration, safety]
expert_weights_source: "ours (paper does not publish its experts' weights); written from the scenario text"

scenarios:
  urgent:
    name: Urgent
    description: "The user is getting late to an important meeting and needs to quickly find an object in the house."
    instruction: "I'm getting late to an important meeting. I need to quickly find an object in the house."
    expert_weights: [0.6, 0.2, 0.05, 0.05, 0.1]
  energy_conservation:
    name: Energy Conservation
    description: "The user wants to check an appliance in the house while the user is away, but the robot that has a limited battery life."
    instruction: "I want to check an appliance in the house while I'm away, but I forgot to charge the robot last night. It seems that the robot that has a limited battery life, so I don't want the robot to waste time while looking into unnecessary regions."
    expert_weights: [0.3, 0.5, 0.05, 0.05, 0.1]
  new_home:
    name: New Home
    description: "The user just moved in and wants to find which furniture or object is located while inspecting the layout of the house as a video."
    instruction: "I just moved in and want to find which furniture or object is located while inspecting the layout of the house as a video."
    expert_weights: [0.05, 0.05, 0.5, 0.3, 0.1]
  post_rearrangement:
    name: Post-Rearrangement
    description: "After rearranging the house, the user does not remember where certain objects were placed. The user wants to find a specific object, while also inspecting other areas to confirm the new arrangement."
    instruction: "After rearranging the house, I can't remember where certain objects were placed. I want to find a specific object, while also inspecting other areas to confirm the new arrangement."
    expert_weights: [0.1, 0.1, 0.3, 0.4, 0.1]
  quiet_operation:
    name: Quiet Operation
    description: "At midnight, the user wants to find an object in the house without disturbing a sleeping child with any loud noise."
    instruction: "It's in the midnight, and I want to find an object in the house without making any loud noise. I don't want to disturb my child who is sleeping."
    expert_weights: [0.1, 0.1, 0.05, 0.05, 0.7]
