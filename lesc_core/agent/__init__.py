"""What learns: both SACs, φ (Eq. 9), RND (Eq. 6's e(s)), V(s, g) (Eq. 3), their networks, hand-derived gradients,
the lean Adam step, the one network factory, numpy batch-1 inference, and the replay buffer B they train on."""
