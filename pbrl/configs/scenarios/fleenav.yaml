# FleeNav scenarios (K = 3). The paper gives reward weights for two scenarios in its Method
# section (Sec. 3, first paragraph): "For the Quiet Operation scenario, it is desirable to give
# high weight to safety like [0,0.3,0.7] ... reward weights such as [1,0,0] would be aligned with
# the Urgent scenario" - these are the paper's own numbers. Descriptions: Supp. B.2 (the ObjectNav
# wording; the paper gives no FleeNav-specific text).
objectives: [time_efficiency, house_exploration, safety]
expert_weights_source: "paper, Sec. 3 (Method), first paragraph"

scenarios:
  urgent:
    name: Urgent
    description: "The user is getting late to an important meeting and needs to quickly find an object in the house."
    expert_weights: [1.0, 0.0, 0.0]
  quiet_operation:
    name: Quiet Operation
    description: "At midnight, the user wants to find an object in the house without disturbing a sleeping child with any loud noise."
    expert_weights: [0.0, 0.3, 0.7]
