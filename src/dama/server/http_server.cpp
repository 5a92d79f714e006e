#include "dama/server/http_server.h"

#include <httplib.h>

#include <sstream>
#include <utility>
#include <vector>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/log.h"

namespace fs = std::filesystem;

namespace dama::server {
namespace {

using httplib::Request;
using httplib::Response;

void reply_json(Response& res, const Json& value, int status = 200) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(value.dump(), "application/json");
}

void reply_error(Response& res, int status, const std::string& message) {
  reply_json(res, {{"error", message}, {"status", status}}, status);
}

// Every handler's exceptions become JSON replies: the server itself never stops on a request.
template <typename Handler>
httplib::Server::Handler guarded(Handler handler) {
  return [handler](const Request& req, Response& res) {
    try {
      handler(req, res);
    } catch (const RequestError& e) {
      reply_error(res, e.status(), e.what());
    } catch (const Error& e) {
      reply_error(res, 400, e.source() + ": " + e.detail());
    } catch (const Json::exception& e) {
      reply_error(res, 400, std::string("malformed request: ") + e.what());
    } catch (const fs::filesystem_error& e) {
      reply_error(res, 400, e.what());
    } catch (const std::exception& e) {
      log_warn("dama view: internal error on ", req.method, " ", req.path, ": ", e.what());
      reply_error(res, 500, std::string("internal error: ") + e.what());
    }
  };
}

Json request_object(const Request& req) {
  Json body;
  try {
    body = Json::parse(req.body);
  } catch (const Json::parse_error& e) {
    throw RequestError(400, std::string("malformed JSON: ") + e.what());
  }
  if (!body.is_object()) throw RequestError(400, "the request body must be a JSON object");
  return body;
}

template <typename T>
T field(const Json& body, const std::string& key, const T& fallback) {
  const auto it = body.find(key);
  if (it == body.end() || it->is_null()) return fallback;
  try {
    return it->get<T>();
  } catch (const Json::exception&) {
    throw RequestError(400, "field '" + key + "' has the wrong type");
  }
}

std::string required_string(const Json& body, const std::string& key) {
  const auto value = field<std::string>(body, key, "");
  if (value.empty()) throw RequestError(400, "field '" + key + "' is required");
  return value;
}

int avatar_field(const Json& body, const ViewerSession& session) {
  const int i = field<int>(body, "avatar", 0);
  if (i < 0 || i >= session.num_avatars())
    throw RequestError(404, "no avatar " + std::to_string(i));
  return i;
}

int avatar_param(const Request& req, const ViewerSession& session) {
  return parse_avatar_index(req.get_param_value("avatar"), session.num_avatars());
}

const char* content_type(const fs::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json" || ext == ".map") return "application/json";
  if (ext == ".png") return "image/png";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".wasm") return "application/wasm";
  return "application/octet-stream";
}

bool path_within(const fs::path& path, const fs::path& root) {
  auto mismatch = std::mismatch(root.begin(), root.end(), path.begin(), path.end());
  return mismatch.first == root.end();
}

std::vector<std::string> split_segments(const std::string& path) {
  std::vector<std::string> out;
  std::string segment;
  std::istringstream in(path);
  while (std::getline(in, segment, '/')) out.push_back(segment);
  return out;
}

}  // namespace

std::optional<fs::path> resolve_static(const fs::path& root, const std::string& url_path) {
  if (url_path.empty() || url_path[0] != '/') return std::nullopt;
  if (url_path.find('\\') != std::string::npos || url_path.find('\0') != std::string::npos) {
    return std::nullopt;
  }
  std::string relative = url_path.substr(1);
  if (relative.empty()) relative = "index.html";
  const auto segments = split_segments(relative);
  if (segments.empty()) return std::nullopt;
  for (const auto& s : segments) {
    if (s.empty() || s[0] == '.') return std::nullopt;  // "//", "..", ".", hidden files
  }
  if (segments[0] == "node_modules") {
    static const char* const kLibraries[] = {"node_modules/three/build/",
                                             "node_modules/@mkkellogg/gaussian-splats-3d/build/"};
    bool allowed = false;
    for (const char* prefix : kLibraries) allowed = allowed || relative.rfind(prefix, 0) == 0;
    if (!allowed) return std::nullopt;
  }
  std::error_code ec;
  const fs::path base = fs::canonical(root, ec);
  if (ec) return std::nullopt;
  const fs::path file = fs::canonical(base / relative, ec);  // resolves every symlink
  if (ec || !path_within(file, base) || !fs::is_regular_file(file, ec)) return std::nullopt;
  return file;
}

struct ViewerServer::Impl {
  ViewerSession& session;
  ServeOptions options;
  httplib::Server http;

  Impl(ViewerSession& s, ServeOptions o) : session(s), options(std::move(o)) {}
  void routes();
};

void ViewerServer::Impl::routes() {
  // Compressing replies with Brotli at its highest quality costs seconds per script: serve
  // uncompressed (the server is local).
  http.set_pre_routing_handler([](const Request& req, Response&) {
    const_cast<Request&>(req).headers.erase("Accept-Encoding");
    return httplib::Server::HandlerResponse::Unhandled;
  });
  http.set_payload_max_length(options.max_body_bytes);
  // cpp-httplib's default also sets SO_REUSEPORT, which lets a second server share the port.
  http.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  http.set_exception_handler([](const Request&, Response& res, std::exception_ptr) {
    reply_error(res, 500, "internal error");
  });
  http.set_logger([](const Request& req, const Response& res) {
    log_verbose("dama view: ", req.method, " ", req.target, " → ", res.status,
                res.status >= 400 ? " " + res.body : "");
  });

  ViewerSession& s = session;
  http.Get("/api/overview",
           guarded([&s](const Request&, Response& res) { reply_json(res, s.overview()); }));
  http.Get("/api/layers", guarded([&s](const Request& req, Response& res) {
             reply_json(res, s.layers(avatar_param(req, s)));
           }));
  http.Get("/api/state", guarded([&s](const Request& req, Response& res) {
             reply_json(res, s.state(avatar_param(req, s)));
           }));
  http.Get("/api/progress",
           guarded([&s](const Request&, Response& res) { reply_json(res, s.progress()); }));
  http.Get("/api/splats", guarded([&s](const Request& req, Response& res) {
             const int a = avatar_param(req, s);
             const std::string layer = req.get_param_value("layer");
             if (layer.empty()) throw RequestError(400, "parameter 'layer' is required");
             res.set_content(s.splats(a, layer), "application/octet-stream");
             res.set_header("Cache-Control", "no-store");
             if (req.get_param_value("download") == "1") {
               res.set_header("Content-Disposition", "attachment; filename=\"" + layer + ".ply\"");
             }
           }));
  http.Get("/api/meshes", guarded([&s](const Request& req, Response& res) {
             reply_json(res, s.mesh_files(avatar_param(req, s)));
           }));
  http.Get("/api/mesh", guarded([&s](const Request& req, Response& res) {
             const fs::path file = s.mesh_file(avatar_param(req, s), req.get_param_value("file"));
             res.set_content(read_file(file), content_type(file));
             res.set_header("Content-Disposition",
                            "attachment; filename=\"" + file.filename().string() + "\"");
           }));

  http.Post("/api/visibility", guarded([&s](const Request& req, Response& res) {
              const Json b = request_object(req);
              reply_json(res, s.set_visible(avatar_field(b, s), required_string(b, "layer"),
                                            field<bool>(b, "visible", true)));
            }));
  http.Post("/api/reorder", guarded([&s](const Request& req, Response& res) {
              const Json b = request_object(req);
              const auto order = field<std::vector<std::string>>(b, "order", {});
              if (order.empty()) throw RequestError(400, "field 'order' must list layer names");
              reply_json(res,
                         s.reorder(avatar_field(b, s), order, field<bool>(b, "refine", false)));
            }));
  http.Post("/api/remove", guarded([&s](const Request& req, Response& res) {
              const Json b = request_object(req);
              reply_json(res, s.remove(avatar_field(b, s), required_string(b, "layer")));
            }));
  http.Post("/api/transfer", guarded([&s](const Request& req, Response& res) {
              const Json b = request_object(req);
              ViewerSession::Transfer t;
              t.from = field<int>(b, "from", -1);
              if (t.from < 0 || t.from >= s.num_avatars()) {
                throw RequestError(404, "no source avatar " + std::to_string(t.from));
              }
              t.layer = required_string(b, "layer");
              t.name = field<std::string>(b, "name", "");
              t.replace = field<std::vector<std::string>>(b, "replace", {});
              t.refine = field<bool>(b, "refine", false);
              reply_json(res, s.transfer(avatar_field(b, s), t));
            }));
  http.Post("/api/frame", guarded([&s](const Request& req, Response& res) {
              const Json b = request_object(req);
              reply_json(res, s.show_frame(avatar_field(b, s), field<int>(b, "frame", -1)));
            }));
  http.Post("/api/save", guarded([&s](const Request& req, Response& res) {
              const Json b = request_object(req);
              reply_json(res, s.save(avatar_field(b, s), required_string(b, "out")));
            }));

  http.Get("/api/.*", guarded([](const Request& req, Response& res) {
             reply_error(res, 404, "no API endpoint " + req.path);
           }));
  http.Post(".*", guarded([](const Request& req, Response& res) {
              reply_error(res, 404, "no API endpoint " + req.path);
            }));
  const fs::path root = options.static_dir;
  http.Get(".*", guarded([root](const Request& req, Response& res) {
             const auto file = resolve_static(root, req.path);
             if (!file) throw RequestError(404, "not found: " + req.path);
             res.set_content(read_file(*file), content_type(*file));
             res.set_header("Cache-Control", "no-cache");
           }));
}

ViewerServer::ViewerServer(ViewerSession& session, ServeOptions options)
    : impl_(std::make_unique<Impl>(session, std::move(options))) {
  require(fs::is_regular_file(impl_->options.static_dir / "index.html"),
          impl_->options.static_dir.string(), "the viewer's page (index.html) is not there");
  impl_->routes();
}

ViewerServer::~ViewerServer() = default;

int ViewerServer::bind() {
  auto& o = impl_->options;
  const std::string where = o.host + ":" + std::to_string(o.port);
  if (o.port == 0) {
    const int port = impl_->http.bind_to_any_port(o.host);
    require(port > 0, "--host", "cannot listen on " + o.host);
    return port;
  }
  require(impl_->http.bind_to_port(o.host, o.port), "--port",
          "cannot listen on " + where + " (in use, or not an address of this machine)");
  return o.port;
}

void ViewerServer::run() {
  impl_->http.listen_after_bind();
}

void ViewerServer::stop() {
  impl_->http.stop();
}

}  // namespace dama::server
