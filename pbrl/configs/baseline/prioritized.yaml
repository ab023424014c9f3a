# @package baseline
# Prioritized EmbCLIP: one policy per objective, fixed spiked weights (objective nu times the others),
# no weight input. All K:  pbrl train -m baseline=prioritized baseline.objective=0,1,2,3,4
name: prioritized
objective: 0             # index of the prioritised objective
