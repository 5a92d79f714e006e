#pragma once
// The HTTP side of `dama view` (cpp-httplib): the page's static files and the JSON API over a
// ViewerSession. Every API error is JSON {"error": message} with a 4xx status (5xx only for
// internal failures); no request can stop the server.
//
//   GET  /api/overview                    avatars, motion frames, dataset viewpoints
//   GET  /api/layers[?avatar=i]           layers in stacking order (name, label, gaussians,
//   visible) GET  /api/state[?avatar=i]            layers, checks of the shown pose, frame, version
//   GET  /api/progress                    the running operation's progress
//   GET  /api/splats?avatar=i&layer=NAME  PLY of a layer ("full": the visible ones) in the shown
//   pose GET  /api/meshes?avatar=i             files of the avatar's meshes/ (from `dama mesh`) GET
//   /api/mesh?avatar=i&file=NAME     one of them POST /api/visibility {avatar, layer, visible} POST
//   /api/reorder    {avatar, order: [names], refine} POST /api/remove     {avatar, layer} POST
//   /api/transfer   {avatar, from, layer, name, replace: [names], refine} POST /api/frame {avatar,
//   frame}        (−1: the avatar's own pose) POST /api/save       {avatar, out}
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "dama/server/viewer_session.h"

namespace dama::server {

struct ServeOptions {
  std::string host = "127.0.0.1";
  int port = 8080;                   // 0: a free port
  std::filesystem::path static_dir;  // the viewer's folder (index.html, app.js, node_modules/)
  std::size_t max_body_bytes = 1 << 20;
};

// The file a static URL path names under `root`, or nothing when it is refused: a `..` segment
// (also percent-encoded: httplib decodes the path first), a backslash or NUL, a path that
// resolves outside `root` (symlinks included), a hidden file, or anything under node_modules/
// other than the two libraries' build folders. "/" is index.html.
std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& root,
                                                    const std::string& url_path);

class ViewerServer {
 public:
  ViewerServer(ViewerSession& session, ServeOptions options);
  ~ViewerServer();
  ViewerServer(const ViewerServer&) = delete;
  ViewerServer& operator=(const ViewerServer&) = delete;

  // Binds the socket; returns the port (throws dama::Error when the address is taken).
  int bind();
  // Serves until stop() is called (from a signal handler's thread or another thread).
  void run();
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dama::server
