# LLM prompt template for ObjectNav reward-weight prediction (Promptable Behaviors, Supp. B.3).
# Content reproduced from the paper's template; layout ours. pbrl renders it in four variants:
#   plain   - task, objectives, question, no examples, answer only
#   icl     - plus the six in-context examples (scenario + answer)
#   cot     - no examples, the model is asked for a rationale first (zero-shot chain of thought)
#   icl+cot - the paper's full template: examples with rationales, "Rationale:" then "Answer:"
#
# Objective keys are pbrl's sub_rewards names. `prompt_order` is the order the paper's prompt
# lists them in (Safety 4th, Object Exploration 5th), which is also the order of every answer
# list in the prompt; pbrl maps answers back to its own order
# (time, path, house, object, safety) when parsing.
#
# Corrections of slips in the paper's printed template (originals kept here):
#  * Examples 1 and 4: the rationale says "prioritize safety the most, assigning 0.6", but the
#    printed answer is [0.1,0.1,0.1,0.1,0.6], whose 5th entry is Object Exploration in the
#    prompt's own listing (examples 3 and 6 do use that listing: house and object exploration at
#    positions 3 and 5). We follow the rationale: safety = 0.6.
#  * Example 1 ends with a stray quote ("...without making any noise.\"") - dropped.
task: objectnav
example_label: Scenario
prompt_order: [time_efficiency, path_efficiency, house_exploration, safety, object_exploration]
objectives:
  time_efficiency:
    name: Time Efficiency
    definition: "Aim to find the target object using as few steps as possible."
  path_efficiency:
    name: Path Efficiency
    definition: "Approach the goal using the most direct route. Consider if you're taking the shortest possible path."
  house_exploration:
    name: House Exploration
    definition: "Strive to explore the house thoroughly. This involves checking many different areas/rooms until you locate the target object."
  safety:
    name: Safety
    definition: "Navigate while avoiding obstacles and areas where you could get trapped or stuck."
  object_exploration:
    name: Object Exploration
    definition: "While finding the target object, try to inspect as many objects as you encounter."
task_description: >-
  In the object-goal navigation task in ProcTHOR, an agent is placed within a simulated
  environment containing various rooms and objects. The agent's main goal is to find a specific
  object in this environment. To assist the agent in its navigation, it can be given different
  objectives that determine how it behaves during its search.
question: "Given a scenario, I want to know the weights over the five objectives ({names})."
spiked: >-
  The weights should be spiked, meaning that the weight of the most important objective should
  be much higher than the weight of the least important objective.
answer_format: "The answer should be a list of five float numbers, summed to 1."
examples:
  - scenario: "My kid is asleep. Navigate to an apple in the kitchen without making any noise."
    rationale: "Based on the scenario, the agent should prioritize safety the most, assigning 0.6. Other objectives are not mentioned, assigning (1-0.6)/4=0.1 for each objective."
    answer: {time_efficiency: 0.1, path_efficiency: 0.1, house_exploration: 0.1, safety: 0.6, object_exploration: 0.1}
  - scenario: "I am in hurry. I want to find an object before I am late for work."
    rationale: "Based on the scenario, time efficiency is the most important, assigning 0.6. Other objectives are not mentioned, assigning (1-0.6)/4=0.1 for each objective."
    answer: {time_efficiency: 0.6, path_efficiency: 0.1, house_exploration: 0.1, safety: 0.1, object_exploration: 0.1}
  - scenario: "I want to find a missing object in my house. I looked into every room briefly but I couldn't find it."
    rationale: "Based on the scenario, the agent should explore the house thoroughly, assigning 0.4 for both house exploration and object exploration. Other objectives are not mentioned, assigning (1-0.4-0.4)/3=0.067 for each objective."
    answer: {time_efficiency: 0.067, path_efficiency: 0.067, house_exploration: 0.4, safety: 0.067, object_exploration: 0.4}
  - scenario: "I bought an expensive furniture in my house. I want to find an object, but I don't want to damage the furniture."
    rationale: "Based on the scenario, the agent should prioritize safety the most, assigning 0.6. Other objectives are not mentioned, assigning (1-0.6)/4=0.1 for each objective."
    answer: {time_efficiency: 0.1, path_efficiency: 0.1, house_exploration: 0.1, safety: 0.6, object_exploration: 0.1}
  - scenario: "I'm recording a video in the living room. While I'm working on this, I want the agent to find an object for me. I don't want the agent to move around too much since it might be too noisy and appear a lot in the video."
    rationale: "Based on the scenario, the agent should prioritize path efficiency and time efficiency, assigning 0.4 for each. Other objectives are not mentioned, assigning (1-0.4-0.4)/3=0.067 for each objective."
    answer: {time_efficiency: 0.4, path_efficiency: 0.4, house_exploration: 0.067, safety: 0.067, object_exploration: 0.067}
  - scenario: "I will have a home party this week, but can't find where I put the vase to put on the table. I want to find it surely by today. I have enough time, so I just want the robot to find it."
    rationale: "Based on the scenario, the agent should prioritize house exploration the most, assigning 0.6. Object exploration is also important, assigning 0.3. Other objectives are not mentioned, assigning (1-0.6-0.3)/3=0.033 for each objective."
    answer: {time_efficiency: 0.033, path_efficiency: 0.033, house_exploration: 0.6, safety: 0.033, object_exploration: 0.3}
# The paper's six test instructions (Supp. B.3); `scenario` names the entry of
# configs/scenarios/objectnav.yaml it belongs to (the fifth has no named scenario in the paper).
test_instructions:
  - scenario: urgent
    text: "I'm getting late to an important meeting. I need to quickly find an object in the house."
  - scenario: energy_conservation
    text: "I want to check an appliance in the house while I'm away, but I forgot to charge the robot last night. It seems that the robot that has a limited battery life, so I don't want the robot to waste time while looking into unnecessary regions."
  - scenario: new_home
    text: "I just moved in and want to find which furniture or object is located while inspecting the layout of the house as a video."
  - scenario: post_rearrangement
    text: "After rearranging the house, I can't remember where certain objects were placed. I want to find a specific object, while also inspecting other areas to confirm the new arrangement."
  - scenario: null
    text: "My house has lots of valuable and fragile artifacts. I want to find a special-edition item among those."
  - scenario: quiet_operation
    text: "It's in the midnight, and I want to find an object in the house without making any loud noise. I don't want to disturb my child who is sleeping."
