//! Tuning: particle swarm optimisation (Sec. 4.4.3).
