"""The five behavior modules of Kang et al. (2008): GTM, FSTM, CFM, PRM, WM (pure numpy functions)."""
