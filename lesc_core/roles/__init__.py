"""The roles as transport-free cores and thin nodes: the actor (Algorithm 2's decisions), the learner core and its
node, the split low learner, the planner node, and the episode assembler (batches → episodes)."""
