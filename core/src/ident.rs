//! Least-squares ARX identification (Sec. 2.3.2).
