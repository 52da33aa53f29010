//! The error-regression engine: online planning and goal inference (paper Sec. 3.3-3.4).
