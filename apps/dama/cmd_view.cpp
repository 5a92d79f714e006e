// dama view: a local web viewer for layered avatars — toggle, reorder, remove, transfer, animate,
// save — served over HTTP until Ctrl-C.
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <memory>
#include <thread>

#include "command.h"
#include "dama/core/error.h"
#include "dama/core/log.h"
#include "dama/render/rasterize.h"
#include "dama/server/http_server.h"

namespace fs = std::filesystem;

namespace {

struct Args {
  std::vector<std::string> avatars;
  std::string motion, frames, up = "z", translation = "relative", data, body_model,
                              host = "127.0.0.1", viewer_dir;
  double fps = 0, gap_mm = 2;
  int port = 8080;
  dama::compose::RefineOptions refine;
};

// The page's folder: --viewer-dir, $DAMA_VIEWER_DIR, or viewer/ in a folder above the executable
// (build/apps/dama/dama in a checkout).
fs::path viewer_dir(const Args& a) {
  auto usable = [](const fs::path& dir) { return fs::is_regular_file(dir / "index.html"); };
  if (!a.viewer_dir.empty()) return a.viewer_dir;
  if (const char* env = std::getenv("DAMA_VIEWER_DIR")) return env;
  std::error_code ec;
  fs::path dir = fs::read_symlink("/proc/self/exe", ec).parent_path();
  for (int up = 0; !ec && up < 6 && !dir.empty(); ++up, dir = dir.parent_path()) {
    if (usable(dir / "viewer")) return dir / "viewer";
    if (dir == dir.root_path()) break;
  }
  throw dama::Error("--viewer-dir",
                    "cannot find the viewer's page (viewer/index.html); give --viewer-dir or "
                    "set DAMA_VIEWER_DIR");
}

void require_libraries(const fs::path& dir) {
  for (const char* f : {"node_modules/three/build/three.module.js",
                        "node_modules/@mkkellogg/gaussian-splats-3d/build/"
                        "gaussian-splats-3d.module.js"}) {
    dama::require(fs::is_regular_file(dir / f), (dir / f).string(),
                  "missing: install the viewer's packages with `npm ci` in " + dir.string() +
                      " (scripts/setup.sh does)");
  }
}

// The write end of the pipe that the stop signals' handler writes to (-1 before it is made).
int stop_pipe_write = -1;

extern "C" void write_stop_byte(int) {
  const char byte = 1;
  [[maybe_unused]] const ssize_t written = write(stop_pipe_write, &byte, 1);
}

// SIGINT and SIGTERM write a byte to a pipe that serve_until_signal reads. A handler, not a
// blocked signal taken by sigwait: a thread that libtorch started before main (newer ones do)
// would keep the signal unblocked and take its default action, ending the process at once.
int catch_stop_signals() {
  int fds[2];
  dama::require(pipe(fds) == 0, "dama view", "cannot make the pipe for Ctrl-C");
  stop_pipe_write = fds[1];
  struct sigaction action {};
  action.sa_handler = write_stop_byte;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  return fds[0];
}

// Serves until a stop signal; one thread waits on the pipe, so the server stops outside the
// signal handler.
void serve_until_signal(dama::server::ViewerServer& server, int stop_pipe_read) {
  std::thread waiter([&server, stop_pipe_read] {
    char byte = 0;
    while (read(stop_pipe_read, &byte, 1) < 0 && errno == EINTR) {
    }
    if (byte == 1) dama::log_info("dama view: stopping");
    server.stop();
  });
  server.run();
  const char stopped_by_itself = 2;  // wakes the waiter
  [[maybe_unused]] const ssize_t written = write(stop_pipe_write, &stopped_by_itself, 1);
  waiter.join();
}

void setup(CLI::App& cmd) {
  auto args = std::make_shared<Args>();
  cmd.add_option("--avatar", args->avatars,
                 "avatar directory (repeat: the first is edited, the others are sources for "
                 "transfers and can be viewed too)")
      ->required();
  cmd.add_option("--motion", args->motion,
                 "AMASS SMPL-X motion (or one body.npz/.json): a frame slider and play");
  cmd.add_option("--frames", args->frames, "a:b:step of the (resampled) motion (default all)");
  cmd.add_option("--fps", args->fps, "resample the motion to this frame rate (default: keep)")
      ->check(dama::cli::finite_in(0, 1000));
  cmd.add_option("--up", args->up, "the motion's world up axis: z (AMASS, default) | y");
  cmd.add_option("--translation", args->translation,
                 "relative (motion translation from its first frame, default) | none");
  cmd.add_option("--data", args->data, "dataset directory: its cameras become viewpoints");
  cmd.add_option("--body-model", args->body_model, "SMPL-X model file or folder (smplx avatars)");
  cmd.add_option("--port", args->port, "port (default 8080; 0: a free one)")
      ->check(CLI::Range(0, 65535));
  cmd.add_option("--host", args->host,
                 "address to listen on (default 127.0.0.1: this machine only)");
  cmd.add_option("--viewer-dir", args->viewer_dir, "the viewer's folder (default: found)");
  cmd.add_option("--gap-mm", args->gap_mm, "gap between stacked layers in mm (default 2)")
      ->check(dama::cli::finite_in(0, 100));
  cmd.add_option("--iterations", args->refine.iterations, "refinement iterations (default 200)")
      ->check(CLI::Range(1, 100000));
  cmd.add_option("--refine-res", args->refine.resolution,
                 "refinement render size in pixels (default 256)")
      ->check(CLI::Range(16, 4096));
  dama::cli::add_device_option(cmd, args->refine.device, "where the refinements run");
  cmd.callback([args] {
    dama::render::select_device(args->refine.device);
    const int stop_pipe_read = catch_stop_signals();  // a Ctrl-C while loading stops it once served
    const fs::path dir = viewer_dir(*args);
    require_libraries(dir);
    dama::require(args->up == "z" || args->up == "y", "--up", "must be z or y");
    dama::server::SessionOptions o;
    for (const auto& a : args->avatars) o.avatars.emplace_back(a);
    o.motion = args->motion;
    if (!args->frames.empty()) o.sequence.frames = dama::animate::parse_frame_range(args->frames);
    o.sequence.fps = args->fps;
    o.sequence.z_up = args->up == "z";
    o.sequence.translation = dama::animate::translation_from_string(args->translation);
    o.data = args->data;
    o.body_model = args->body_model;
    o.refine = args->refine;
    o.gap = args->gap_mm / 1000;
    dama::server::ViewerSession session(o);
    dama::server::ServeOptions so;
    so.host = args->host;
    so.port = args->port;
    so.static_dir = dir;
    dama::server::ViewerServer server(session, so);
    const int port = server.bind();
    const std::string host =
        args->host.find(':') != std::string::npos ? "[" + args->host + "]" : args->host;
    // The URL goes to stdout whatever the log level: scripts read it to find a free port.
    std::printf("dama view: serving http://%s:%d/ (Ctrl-C stops)\n", host.c_str(), port);
    std::fflush(stdout);
    serve_until_signal(server, stop_pipe_read);
  });
}

const dama::cli::Registration reg("view",
                                  "a local web viewer: toggle, reorder, transfer, animate layers",
                                  setup);

}  // namespace
