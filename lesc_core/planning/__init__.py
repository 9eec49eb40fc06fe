"""What decides an exploratory subgoal: landmarks by FPS and Algorithm 1, the measures of Eqs. 4 and 6–8, the
planner core that combines them for one decision, and the travelled-edge reachability (R22)."""
