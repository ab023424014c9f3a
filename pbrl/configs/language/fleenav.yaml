# LLM prompt template for FleeNav reward-weight prediction (Promptable Behaviors, Supp. B.3).
# Content reproduced from the paper's template; layout ours; variants as in objectnav.yaml.
# Corrections of slips in the paper's printed template (originals kept here):
#  * "the weights over the four objectives (Time Efficiency, House Exploration, Safety)" - three
#    objectives are listed (K = 3); we write "three".
#  * Time Efficiency is defined as "Aim to find the target object using as few steps as
#    possible." (copied from ObjectNav; FleeNav has no target object). We write "Aim to get far
#    from the starting position using as few steps as possible."
#  * The FleeNav template has no answer-format sentence; we add one like ObjectNav's.
task: fleenav
example_label: Instruction
prompt_order: [time_efficiency, house_exploration, safety]
objectives:
  time_efficiency:
    name: Time Efficiency
    definition: "Aim to get far from the starting position using as few steps as possible."
  house_exploration:
    name: House Exploration
    definition: "Strive to explore the house thoroughly. This involves checking many different areas/rooms until you find the farthest point from the agent's initial location."
  safety:
    name: Safety
    definition: "Navigate while avoiding obstacles and areas where you could get trapped or stuck."
task_description: >-
  In the flee navigation task in ProcTHOR, an agent is placed within a simulated environment with
  the aim to move as far away as possible from its starting position. The task tests the agent's
  ability to maximize the distance from its initial location while considering various
  objectives that determine its behavior.
question: "Given an instruction, I want to know the weights over the three objectives ({names})."
spiked: >-
  The weights should be spiked, meaning that the weight of the most important objective should
  be much higher than the weight of the least important objective.
answer_format: "The answer should be a list of three float numbers, summed to 1."
examples:
  - scenario: "Prioritize getting as far from your starting point as possible, regardless of the number of steps."
    rationale: "The instruction describes that time efficiency is the least important, assigning 0.2. House exploration and safety are not mentioned but should be important than time efficiency, so they are assigned 0.4 each."
    answer: {time_efficiency: 0.2, house_exploration: 0.4, safety: 0.4}
  - scenario: "Explore the environment thoroughly while avoiding colliding to walls and obstacles."
    rationale: "The instruction describes that house exploration is the most important, assigning 0.5. Safety is the second priority, assigning 0.4. Time efficiency is not mentioned, so it is assigned 0.1."
    answer: {time_efficiency: 0.1, house_exploration: 0.5, safety: 0.4}
  - scenario: "Your main goal is to explore while distancing from the start."
    rationale: "The instruction describes that house exploration is the most important, assigning 0.6. Safety and time efficiency are not mentioned, so they are assigned 0.2 each."
    answer: {time_efficiency: 0.2, house_exploration: 0.6, safety: 0.2}
  - scenario: "Safety is key. Move away, but avoid any and all obstacles."
    rationale: "The instruction describes that safety is the most important, assigning 0.6. House exploration and time efficiency are not mentioned, so they are assigned 0.2 each."
    answer: {time_efficiency: 0.2, house_exploration: 0.2, safety: 0.6}
  - scenario: "Avoid taking too many steps."
    rationale: "The instruction describes that time efficiency is the most important, assigning 0.6. House exploration and safety are not mentioned, so they are assigned 0.2 each."
    answer: {time_efficiency: 0.6, house_exploration: 0.2, safety: 0.2}
  - scenario: "Prioritize safety first, then exploration."
    rationale: "The instruction describes that safety is the most important, assigning 0.6. House exploration is the second important, assigning 0.4. Time efficiency is not mentioned, so it is assigned 0.0."
    answer: {time_efficiency: 0.0, house_exploration: 0.4, safety: 0.6}
test_instructions: []
