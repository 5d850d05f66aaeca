//! Creep of the piezo stack (Sec. 1.2.2).
