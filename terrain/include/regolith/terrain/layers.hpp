#pragma once
// Height layers with exact analytic gradients, composed into a height graph.
//
// Every node is a function H(x) of a 3-D point x in units of the body radius (surface points lie
// on the unit sphere, x = w), returning the height in metres and its 3-D gradient dH/dx in
// metres per unit of x. On the sphere, grad_S h = P_T dH/dx (metres per radian), and the tile
// derivative is h_U = dH/dx . w_U. Wavelengths are metres along the reference sphere of radius
// `radiusMeters` (the LayerContext), so a layer's lattice scale is k = radius / wavelength.
//
// eval() is the double-precision reference. evalBatch() is the production path: layers with a
// SIMD kernel (fBm, eroded) use it there (float offsets; see noise_simd.hpp), the rest loop over
// eval(). A batch evaluates the graph as a DAG: a node reached along several paths (a layer that
// is also another layer's mask) runs once per batch, a mask runs before the layer it masks, and
// that layer runs only at the points where the mask's weight is not 0.
// Construction validates every parameter and throws regolith::Error naming the parameter, the
// value and the allowed range.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <glm/vec3.hpp>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/noise.hpp"

namespace regolith::terrain {

struct HeightSample {
  double value = 0;      // metres
  glm::dvec3 grad{0.0};  // dH/dx, metres per unit x (per radian on the unit sphere)
};

struct NodeSpec;
class HeightNode;
class BandLimitMemo;
struct LayerKind;

// Scratch memory for batch evaluation; use one per thread. A bump arena whose blocks are kept
// from call to call (after the first calls a batch allocates nothing), and the results of the
// shared nodes for the point sets of the batch in progress.
class BatchScratch {
 public:
  BatchScratch();
  ~BatchScratch();
  BatchScratch(const BatchScratch&) = delete;
  BatchScratch& operator=(const BatchScratch&) = delete;
  // n uninitialised objects of a trivially copyable T, 64-byte aligned, valid until the top-level
  // evalBatch() that is running returns.
  template <class T>
  T* take(std::size_t n) {
    return static_cast<T*>(bytes(n * sizeof(T)));
  }

 private:
  friend class HeightNode;
  void* bytes(std::size_t size);
  void reset();
  struct Block;
  std::vector<Block> blocks_;
  std::size_t block_ = 0;  // the block being filled
  struct Memo {
    const HeightNode* node;
    std::uint64_t set;
    const HeightSample* result;
  };
  std::vector<Memo> memo_;
  struct Coords {
    std::uint64_t set;
    const double* xyz;  // x[n], then y[n], then z[n]
  };
  std::vector<Coords> coords_;
  const std::vector<const HeightNode*>* shared_ = nullptr;  // the running root's shared nodes
  std::uint64_t sets_ = 0;                                  // point sets handed out
  bool running_ = false;
};

// Points of one batch; `id` names the set, so that a shared node's result is reused only for the
// same points.
struct PointSet {
  const glm::dvec3* x = nullptr;
  std::size_t n = 0;
  std::uint64_t id = 0;
};

class HeightNode {
 public:
  virtual ~HeightNode() = default;
  virtual HeightSample eval(const glm::dvec3& x) const = 0;
  // Production path. Results may differ from eval() by float rounding for SIMD layers; they are
  // deterministic and independent of how a batch is split. The first form uses a scratch of its
  // own; pass one (per thread) to make repeated batches allocation-free.
  void evalBatch(const glm::dvec3* x, std::size_t n, HeightSample* out) const;
  void evalBatch(const glm::dvec3* x, std::size_t n, HeightSample* out, BatchScratch& s) const;
  // An upper bound of |H| in metres over the unit sphere (used for bounding shells).
  virtual double maxAbsHeight() const = 0;
  // An upper bound of |dH/dx| in metres per unit x (= per radian on the unit sphere), for safe
  // raymarch steps (docs/math.md 7). Built from per-basis bounds of |grad N| and |Hessian N| that are
  // measured maxima plus 10 % (test_noise checks them), propagated through each layer's chain
  // rule with the triangle inequality.
  virtual double maxGradient() const = 0;
  // One line describing the node and its parameters (for `worldgen info`).
  virtual std::string describe() const = 0;
  // Children, for printing the graph.
  virtual std::vector<const HeightNode*> children() const { return {}; }
  // The node's kind and parameters as plain data (for code generation, e.g. the GPU reference).
  virtual NodeSpec spec() const = 0;
  // Band limiting (docs/streaming.md): the same function without the detail that a tile with
  // texel spacing `texel` (in units of x, i.e. radians on the unit sphere) cannot hold. Each kind
  // keeps a noise octave while its lattice cell 1 / k spans at least its margin in texels
  // (kBandMargin below), and a crater class while its diameter does; nothing is forced in, so a
  // coarse tile may hold nothing of a layer. The last kept octave or class is faded in with one
  // weight (the value and the gradient alike), from 0 at the margin to 1 where the next one
  // enters, so the tile function changes continuously with the texel size.
  // Returns nullptr when nothing would change. Composite nodes limit their children through
  // `memo`, so a node shared in the graph stays one shared node. Use bandLimit() below.
  virtual std::shared_ptr<const HeightNode> withoutDetailBelow(double texel,
                                                               BandLimitMemo& memo) const;

 protected:
  // One node's part of a batch at the points p; children go through evalChild(). The default
  // calls eval() per point.
  virtual void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const;
  // Evaluates child c at p: once per point set when c is shared in the graph being evaluated.
  static void evalChild(const HeightNode& c, const PointSet& p, HeightSample* out,
                        BatchScratch& s);
  // The same as a read-only view, valid until the top-level evalBatch() returns: a shared child's
  // result is not copied (its first evaluation is kept in place), for callers that only read it.
  static const HeightSample* viewChild(const HeightNode& c, const PointSet& p, BatchScratch& s);
  // A new point set (its points differ from the caller's: displaced, or a subset).
  static PointSet newPoints(const glm::dvec3* x, std::size_t n, BatchScratch& s);
  // Whether c is reached along several paths of the running root's graph.
  static bool sharedIn(const HeightNode& c, const BatchScratch& s);
  // The points of p as three arrays (x[n], then y[n], then z[n]) for the SIMD kernels: converted
  // once per point set, however many nodes read them.
  static const double* soaPoints(const PointSet& p, BatchScratch& s);
  // Adds this node's result at p to acc (or sets acc to +0 plus it when `first`), the same
  // operations as evaluating it and adding that: a sum reads a child this way, without the
  // child's own result array. Returns false for nodes that do not implement it (the default).
  virtual bool addPoints(const PointSet& p, HeightSample* acc, bool first, BatchScratch& s) const;
  // c.addPoints() for a node (a sum) on its child c; false, doing nothing, when c is shared in
  // the graph (its result is kept for its other parents: read it with viewChild()).
  static bool addChild(const HeightNode& c, const PointSet& p, HeightSample* acc, bool first,
                       BatchScratch& s) {
    return !sharedIn(c, s) && c.addPoints(p, acc, first, s);
  }
  // Composite nodes call this once their children are set: records the nodes below this one that
  // are reached along more than one path.
  void findShared();

 private:
  // A shared node's result for the point set p, evaluated once and kept in the scratch
  // (evalChild, viewChild).
  static const HeightSample* sharedResult(const HeightNode& c, const PointSet& p, BatchScratch& s);
  std::vector<const HeightNode*> shared_;
};
using NodePtr = std::shared_ptr<const HeightNode>;

// n without the detail a tile of texel spacing `texel` (x units) cannot hold (n itself when
// nothing changes).
NodePtr bandLimit(const NodePtr& n, double texel);

// One band-limit pass over a graph: limits each node once (nullptr: unchanged).
class BandLimitMemo {
 public:
  NodePtr limit(const NodePtr& n, double texel);

 private:
  std::vector<std::pair<const HeightNode*, NodePtr>> done_;
};

// Margins of the band limit: the texels per lattice cell (noise) or per diameter (craters) at
// which a layer kind's octave enters a tile. Chosen by measurement (bench_bandlimit; the table
// and the rule in docs/streaming.md): the smallest cell size at which keeping the octave in a
// Hermite tile costs at most 1/sqrt(2) of the height and of the slope error of leaving it out.
struct BandMargins {
  double fbm = 1.0;            // also the warp's displacement fields
  double billow = 2.0;         // creased (smoothAbs)
  double ridged = 2.0;         // creased
  double eroded = 2.0;         // the erosion term's slope error
  double craters = 2.0;        // per rim diameter
  double simplexFactor = 1.5;  // simplex octaves need this many times their kind's margin
};
inline constexpr BandMargins kBandMargin{};

// Which octaves of a spec a tile keeps: the count and the last one's fade weight.
struct OctaveCut {
  int octaves = 0;
  double fade = 1.0;
};
// Octaves i < count at frequencies k0 ratio^i; keeps those whose cell 1 / k_i is at least
// `margin` texels, fading the last kept one in over one ratio of the texel size.
OctaveCut cutOctaves(double k0, double ratio, int count, double texel, double margin);

struct LayerContext {
  double radiusMeters = 1.0;  // reference radius the wavelengths are measured on
};

// Fractal noise common to fBm, ridged, billow and the warp's displacement fields.
struct NoiseParams {
  NoiseBasis basis = NoiseBasis::Perlin;
  int octaves = 8;                   // 1..32
  double wavelengthMeters = 1000.0;  // of the first octave, > 0
  double lacunarity = 2.0;           // (1, 8]
  double gain = 0.5;                 // (0, 1]
  double amplitudeMeters = 100.0;    // >= 0, weight of the first octave
  std::uint32_t seed = 0;
};

// fBm: H = A sum_i gain^i N_i.
NodePtr makeFbm(const LayerContext& ctx, const NoiseParams& p);
// |.| below is the smooth absolute value sqrt(n^2 + 0.01^2) - 0.01, so every layer is
// differentiable everywhere (Hermite tiles store derivatives; a kinked crest has none).
// Billow: H = A sum_i gain^i (2|N_i| - 1).
NodePtr makeBillow(const LayerContext& ctx, const NoiseParams& p);
// Ridged multifractal (Musgrave): s_i = (offset - |N_i|)^2 * w_i, w_0 = 1,
// w_{i+1} = sat(s_i * ridgeGain) with sat(u) = u (2 - u) for u < 1, else 1 (a C1 clamp);
// H = A sum_i gain^i s_i (>= 0).
struct RidgedParams {
  NoiseParams noise;
  double offset = 1.0;     // (0, 2]
  double ridgeGain = 2.0;  // [0, 8]
};
NodePtr makeRidged(const LayerContext& ctx, const RidgedParams& p);
// Slope-damped ("eroded") fBm, Quilez form written in 3-D (docs/math.md section 10), exact gradient
// through each octave's Hessian: D_i = D_{i-1} + g_i,  H = A sum_i gain^i n_i / (1 + e |D_i|^2).
struct ErodedParams {
  NoiseParams noise;
  double erosion = 1.0;  // e, [0, 100]
};
NodePtr makeEroded(const LayerContext& ctx, const ErodedParams& p);
// Domain warp: H(x) = F(x + (A / R) G(x)), G = three fBm fields (seeds seed, seed+1, seed+2) of
// unit amplitude; the gradient goes through the warp's Jacobian (docs/math.md section 11).
struct WarpParams {
  NoiseParams field;  // the displacement fields; amplitudeMeters is the warp distance A
};
NodePtr makeWarp(const LayerContext& ctx, const WarpParams& p, NodePtr child);

// Crater field (docs/math.md section 8): craters in size classes j = 0..classes-1 with rim radius up
// to maxRadius / 2^j, one candidate per cell of a 3-D lattice scaled to each class, kept with
// probability `density`; radii within a class follow the power law N(>r) ~ r^-slope. Bowl, rim and
// ejecta profile, C1, analytic gradient.
struct CraterParams {
  double maxRadiusMeters = 10000.0;  // rim radius of the largest class, > 0
  int classes = 5;                   // 1..16
  double density = 0.5;              // (0, 1], probability a cell holds a crater
  double powerLawSlope = 2.0;        // [0.5, 4]
  double depthRatio = 0.2;           // depth / diameter, [0, 1]
  double rimRatio = 0.04;            // rim height / diameter, [0, 1]
  double ejectaReach = 2.2;          // ejecta outer radius / rim radius, (1, 4]
  std::uint32_t seed = 0;
};
NodePtr makeCraters(const LayerContext& ctx, const CraterParams& p);

// Composition.
NodePtr makeConstant(double heightMeters);
NodePtr makeSum(std::vector<NodePtr> children);
NodePtr makeScale(NodePtr child, double factor);
NodePtr makeOffset(NodePtr child, double offsetMeters);
// H = child * S((mask - lo) / (hi - lo)), S the smoothstep 3u^2 - 2u^3 clamped to [0, 1]; lo < hi.
NodePtr makeMask(NodePtr child, NodePtr mask, double lo, double hi);

// A node's kind and parameters as plain data. `children` as in HeightNode::children().
struct NodeSpec {
  enum class Kind { Fbm, Billow, Ridged, Eroded, Warp, Craters, Constant, Sum, Affine, Mask, Other };
  Kind kind = Kind::Other;
  // A leaf layer's kind (layer_kinds.hpp), whose GLSL twin writes it; null for composition nodes.
  const LayerKind* layer = nullptr;
  // Parameters a leaf kind keeps for its GLSL twin beyond the fields below, in its own order.
  std::vector<double> params;
  FbmSpec fbm[3];          // noise kinds: fbm[0]; Warp: the three displacement fields
  double amplitude = 0;    // metres (noise layers); Warp: displacement scale A / R (x units)
  double offset = 0, ridgeGain = 0, erosion = 0;  // Ridged / Eroded parameters
  CraterParams craters;
  double radius = 0;       // LayerContext radius (Craters)
  double constant = 0;     // Constant value; Affine: offset
  bool leftOutMean = false;  // Constant: band limiting's mean of what it left out (not a world's)
  double scale = 1;        // Affine
  double low = 0, high = 1;  // Mask
  double lastClassFade = 1;  // Craters: weight of the last class (band limiting)
};

// Prints the graph as an indented tree.
std::string describeGraph(const HeightNode& root);

}  // namespace regolith::terrain
