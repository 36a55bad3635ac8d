"""Pure numerics of rigd: no I/O, no clocks, no globals, so the same code runs in the daemon,
in replay and in offline simulation. Equation numbers are Gandikota & Das (2019)'s."""
