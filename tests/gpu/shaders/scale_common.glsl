// Shared by scale.comp (build time) and the runtime compileGlsl test: one correctly rounded
// multiply, so the host can check the result exactly.
float scaleValue(float x, float factor) { return x * factor; }
