//! Closed-loop analysis of the linear laws on the nominal model.
