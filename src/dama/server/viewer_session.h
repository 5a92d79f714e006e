#pragma once
// What `dama view` serves, without the HTTP: the loaded avatars, each with its current
// composition (reordered, layers removed or transferred in — the inputs are never modified), the
// pose it is shown in (its own, or a frame of a motion), per-layer visibility, the checks of the
// shown pose and the splat PLYs of every layer in that pose. Operations call the code of
// `dama layers`, `dama transfer` and `dama animate`. Thread-safe: state reads take a short lock;
// an operation runs outside it, one at a time per avatar (a second one is refused with 409).
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dama/animate/pose_sequence.h"
#include "dama/avatar/layered_avatar.h"
#include "dama/compose/refine.h"
#include "dama/core/json.h"
#include "dama/geometry/camera.h"

namespace dama::server {

// A refusal with its HTTP status: 400 malformed, 404 unknown avatar/layer/file, 409 busy.
class RequestError : public std::runtime_error {
 public:
  RequestError(int status, const std::string& message)
      : std::runtime_error(message), status_(status) {}
  int status() const noexcept { return status_; }

 private:
  int status_;
};

struct SessionOptions {
  std::vector<std::filesystem::path> avatars;  // at least one
  std::filesystem::path motion;                // optional AMASS motion / body.npz
  animate::SequenceOptions sequence;           // frame range, fps, z-up, translation
  std::filesystem::path data;                  // optional dataset: its cameras become viewpoints
  std::string body_model;                      // SMPL-X model path override (smplx avatars)
  compose::RefineOptions refine;               // transfer/reorder refinement
  double gap = 0.002;                          // metres between stacked layers
};

struct Shown;  // one avatar as drawn: posed composition, PLY bytes, checks (viewer_session.cpp)

class ViewerSession {
 public:
  explicit ViewerSession(const SessionOptions& options);
  ~ViewerSession();
  ViewerSession(const ViewerSession&) = delete;
  ViewerSession& operator=(const ViewerSession&) = delete;

  int num_avatars() const;
  // {avatars: [{index, title, path, gaussians, layers}], frames, fps, cameras}
  Json overview() const;
  // The avatar's layers in stacking order (body outwards): name, label, label_name, color
  // (the label's), mean_color, gaussians, visible, revision (changes when its splats change).
  Json layers(int avatar) const;
  // layers + checks of the shown pose, frame, version, busy, bounds, last operation.
  Json state(int avatar) const;
  // Progress of the running operation: {running, operation, stage, done, total}.
  Json progress() const;

  // Edits; each returns state(avatar). Unknown names → 404, malformed → 400, busy → 409.
  Json set_visible(int avatar, const std::string& layer, bool visible);
  // The named layers take their current slots in this order (compose::reorder_layers); with
  // `refine`, they are refined towards their look before the restack.
  Json reorder(int avatar, const std::vector<std::string>& order, bool refine = false);
  Json remove(int avatar, const std::string& layer);
  struct Transfer {
    int from = 0;
    std::string layer, name;
    std::vector<std::string> replace;
    bool refine = false;
  };
  Json transfer(int avatar, const Transfer& request);
  Json show_frame(int avatar, int frame);  // −1: the avatar's own pose
  // Writes the current composition as a new avatar directory (refuses an existing path and the
  // inputs); returns {out, gaussians}.
  Json save(int avatar, const std::filesystem::path& out);

  // PLY bytes of one layer ("full": every visible layer) in the shown pose.
  std::string splats(int avatar, const std::string& layer) const;
  // Regular files in the avatar's meshes/ folder (the output of `dama mesh`), by name.
  std::vector<std::string> mesh_files(int avatar) const;
  std::filesystem::path mesh_file(int avatar, const std::string& name) const;  // 404 unless listed

 private:
  struct Slot;
  static void update_revisions(Slot& s, const Shown& next);
  Slot& slot(int avatar);
  const Slot& slot(int avatar) const;
  Slot& claim(int avatar, const std::string& operation);  // under the lock; 409 when busy
  void release(Slot& s);                                  // takes the lock
  Json state_locked(const Slot& s) const;
  Json layers_locked(const Slot& s) const;
  // Runs `op` on a deep copy of the avatar outside the lock, then shows the result.
  template <typename Op>
  Json edit(int avatar, const std::string& operation, Op&& op);

  SessionOptions options_;
  std::vector<std::unique_ptr<Slot>> slots_;
  std::vector<geometry::Camera> cameras_;
  mutable std::mutex mutex_;
  struct Progress {
    bool running = false;
    std::string operation, stage;
    long done = 0, total = 0;
  };
  std::shared_ptr<Progress> progress_;
};

// Parses an avatar index from request text ("0", "1", ...); 400 for junk, 404 out of range.
int parse_avatar_index(const std::string& text, int count);

}  // namespace dama::server
