#include "core/eval/part_predictors.h"

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/eval/model_predictor.h"
#include "core/eval/parts_library.h"
#include "core/eval/rigid_part_motion.h"
#include "core/io/mesh_io.h"
#include "core/retarget/temporal_filter.h"

namespace rigless {
namespace {

using Parts = std::shared_ptr<const std::vector<int32_t>>;

enum class Role { kSource, kTarget };
const char* RoleName(Role role) { return role == Role::kSource ? "source" : "target"; }

// The parts of one rest mesh of a case: from the case, a library or a model.
using PartsFunction =
    std::function<absl::StatusOr<std::vector<int32_t>>(const EvalCase&, Role, const Mesh& rest)>;

// Per-part rigid transfer with parts from `parts_of`, computed once per rest mesh file.
// With `self_fit` the target is moved by its own ground-truth motion (read from
// EvalCase::target_posed) instead of the source's.
class RigidPartMotionPredictor final : public Predictor {
 public:
  RigidPartMotionPredictor(std::string name, PartsFunction parts_of, bool self_fit,
                           RigidPartMotionOptions transfer_options,
                           std::optional<PartTransformFilter> filter)
      : name_(std::move(name)),
        parts_of_(std::move(parts_of)),
        self_fit_(self_fit),
        transfer_options_(transfer_options),
        filter_(std::move(filter)) {}

  std::string name() const override { return name_; }

  void BeginStream() override {
    if (filter_) filter_->Reset();
  }

  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    const EvalCase& c = request.eval_case;
    Prediction prediction;
    RIGLESS_ASSIGN_OR_RETURN(const Parts target_parts,
                             PartsOf(c, Role::kTarget, c.target_rest, request.target_rest));
    prediction.target_rest_parts = *target_parts;
    if (self_fit_) {
      RIGLESS_ASSIGN_OR_RETURN(const RigidPartMotion* transfer,
                               TransferFor(c.target_rest, request.target_rest, target_parts,
                                           c.target_rest, request.target_rest, target_parts));
      // The bound reads the answer on purpose: its own posed target is the "source".
      RIGLESS_ASSIGN_OR_RETURN(const Mesh truth, ReadMesh(c.target_posed));
      RIGLESS_ASSIGN_OR_RETURN(prediction.target_posed, Pose(*transfer, truth.vertices));
      return prediction;
    }
    RIGLESS_ASSIGN_OR_RETURN(const Parts source_parts,
                             PartsOf(c, Role::kSource, c.source_rest, request.source_rest));
    prediction.source_rest_parts = *source_parts;
    RIGLESS_ASSIGN_OR_RETURN(const RigidPartMotion* transfer,
                             TransferFor(c.source_rest, request.source_rest, source_parts,
                                         c.target_rest, request.target_rest, target_parts));
    RIGLESS_ASSIGN_OR_RETURN(prediction.target_posed, Pose(*transfer, request.source_posed));
    return prediction;
  }

 private:
  absl::StatusOr<Parts> PartsOf(const EvalCase& c, Role role, const std::filesystem::path& path,
                                const Mesh& rest) {
    if (const auto it = parts_.find(path); it != parts_.end()) return it->second;
    absl::StatusOr<std::vector<int32_t>> parts = parts_of_(c, role, rest);
    if (!parts.ok()) {
      return absl::Status(
          parts.status().code(),
          absl::StrCat(RoleName(role), " rest ", path.string(), ": ", parts.status().message()));
    }
    Parts shared = std::make_shared<const std::vector<int32_t>>(*std::move(parts));
    parts_.emplace(path, shared);
    return shared;
  }

  // Frames of a clip, and consecutive cases of one pair, reuse the last transfer.
  absl::StatusOr<const RigidPartMotion*> TransferFor(const std::filesystem::path& source_path,
                                                     const Mesh& source_rest,
                                                     const Parts& source_parts,
                                                     const std::filesystem::path& target_path,
                                                     const Mesh& target_rest,
                                                     const Parts& target_parts) {
    if (!transfer_ || transfer_source_ != source_path || transfer_target_ != target_path) {
      transfer_.reset();
      RIGLESS_ASSIGN_OR_RETURN(RigidPartMotion transfer,
                               RigidPartMotion::Create(source_rest, *source_parts, target_rest,
                                                       *target_parts, transfer_options_));
      transfer_.emplace(std::move(transfer));
      transfer_source_ = source_path;
      transfer_target_ = target_path;
    }
    return &*transfer_;
  }

  absl::StatusOr<Vertices> Pose(const RigidPartMotion& transfer, const Vertices& source_posed) {
    RIGLESS_ASSIGN_OR_RETURN(PartTransforms motion, transfer.FitSource(source_posed));
    if (filter_) {
      RIGLESS_ASSIGN_OR_RETURN(motion, filter_->Apply(motion));
    }
    return transfer.PoseTarget(motion);
  }

  std::string name_;
  PartsFunction parts_of_;
  bool self_fit_;
  RigidPartMotionOptions transfer_options_;
  std::optional<PartTransformFilter> filter_;
  std::map<std::filesystem::path, Parts> parts_;
  std::optional<RigidPartMotion> transfer_;
  std::filesystem::path transfer_source_, transfer_target_;
};

// "oracle+smooth10+filter0.6:ARG" style names; the suffixes appear only when set.
std::string Name(const char* base, const PartPredictorOptions& options,
                 const std::filesystem::path& argument) {
  return absl::StrCat(
      base, options.smooth_steps > 0 ? absl::StrCat("+smooth", options.smooth_steps) : "",
      options.temporal_smoothing > 0 ? absl::StrCat("+filter", options.temporal_smoothing) : "",
      argument.empty() ? "" : absl::StrCat(":", argument.string()));
}

absl::StatusOr<std::unique_ptr<Predictor>> Make(const char* base,
                                                const PartPredictorOptions& options,
                                                const std::filesystem::path& argument,
                                                PartsFunction parts_of, bool self_fit) {
  if (options.smooth_steps < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("smooth steps must be >= 0, got ", options.smooth_steps));
  }
  std::optional<PartTransformFilter> filter;
  if (options.temporal_smoothing != 0) {
    RIGLESS_ASSIGN_OR_RETURN(
        filter, PartTransformFilter::Create({.smoothing = options.temporal_smoothing,
                                             .speed_scale = options.temporal_speed_scale}));
  }
  return std::unique_ptr<Predictor>(std::make_unique<RigidPartMotionPredictor>(
      Name(base, options, argument), std::move(parts_of), self_fit,
      RigidPartMotionOptions{.smooth_steps = options.smooth_steps}, std::move(filter)));
}

}  // namespace

absl::StatusOr<std::unique_ptr<Predictor>> MakeOraclePredictor(
    const PartPredictorOptions& options, const std::filesystem::path& library) {
  auto characters = std::make_shared<std::vector<LibraryCharacter>>();
  if (!library.empty()) {
    RIGLESS_ASSIGN_OR_RETURN(*characters, ReadPartsLibrary(library));
  }
  PartsFunction parts_of = [characters, library](
                               const EvalCase& c, Role role,
                               const Mesh& rest) -> absl::StatusOr<std::vector<int32_t>> {
    const std::optional<std::filesystem::path>& file =
        role == Role::kSource ? c.source_parts : c.target_parts;
    if (file) return ReadPartsFile(*file, rest.num_vertices());
    if (const LibraryCharacter* same = FindIdenticalMesh(*characters, rest.vertices)) {
      return same->parts;
    }
    return absl::InvalidArgumentError(absl::StrCat(
        "the oracle needs ground-truth parts: the case has no ", RoleName(role), "_parts",
        library.empty() ? " and no parts library was given"
                        : absl::StrCat(" and no rest mesh of the library ", library.string(),
                                       " has the same vertices")));
  };
  return Make("oracle", options, library, std::move(parts_of), /*self_fit=*/false);
}

absl::StatusOr<std::unique_ptr<Predictor>> MakeNearestPartsPredictor(
    const std::filesystem::path& library, const PartPredictorOptions& options) {
  RIGLESS_ASSIGN_OR_RETURN(std::vector<LibraryCharacter> characters, ReadPartsLibrary(library));
  RIGLESS_ASSIGN_OR_RETURN(NearestPartsLabeler labeler,
                           NearestPartsLabeler::Create(std::move(characters)));
  auto shared = std::make_shared<const NearestPartsLabeler>(std::move(labeler));
  PartsFunction parts_of = [shared](const EvalCase& c, Role role, const Mesh& rest) {
    const std::filesystem::path& path = role == Role::kSource ? c.source_rest : c.target_rest;
    return shared->Label(rest.vertices, PartFamily(c.group), CharacterKey(path));
  };
  return Make("nn-parts", options, library, std::move(parts_of), /*self_fit=*/false);
}

absl::StatusOr<std::unique_ptr<Predictor>> MakeSelfFitPredictor(
    const std::filesystem::path& weights, const PartPredictorOptions& options) {
  RIGLESS_ASSIGN_OR_RETURN(PreparedMeshCache loaded, PreparedMeshCache::Load(weights));
  auto cache = std::make_shared<PreparedMeshCache>(std::move(loaded));
  PartsFunction parts_of = [cache](const EvalCase& c, Role role,
                                   const Mesh& rest) -> absl::StatusOr<std::vector<int32_t>> {
    const std::filesystem::path& path = role == Role::kSource ? c.source_rest : c.target_rest;
    RIGLESS_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedMesh> prepared,
                             cache->Get(path, rest, absl::StrCat(RoleName(role), " rest")));
    return prepared->PartIds();
  };
  return Make("self-fit", options, weights, std::move(parts_of), /*self_fit=*/true);
}

}  // namespace rigless
