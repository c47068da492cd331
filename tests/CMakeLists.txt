# Test tiers: unit (CPU, always), stability (extreme cases, CPU), gpu (lavapipe), bench (prints).
add_subdirectory(unit)
add_subdirectory(bench)
