// The viewer server's static-file resolution (traversal, symlinks, the node_modules allowlist)
// and request parsing.
#include <gtest/gtest.h>

#include <filesystem>

#include "dama/server/http_server.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using dama::server::resolve_static;

namespace {

struct ViewerFolder {
  dama::test::TempDir dir{"dama_viewer"};
  fs::path root = dir / "viewer";
  ViewerFolder() {
    fs::create_directories(root / "node_modules/three/build");
    fs::create_directories(root / "node_modules/puppeteer-core");
    dama::test::write_bytes(root / "index.html", "<html>");
    dama::test::write_bytes(root / "app.js", "//");
    dama::test::write_bytes(root / ".hidden", "x");
    dama::test::write_bytes(root / "node_modules/three/build/three.module.js", "//");
    dama::test::write_bytes(root / "node_modules/puppeteer-core/package.json", "{}");
    dama::test::write_bytes(dir / "secret.txt", "secret");
  }
};

}  // namespace

TEST(ServerStatic, ServesTheViewerFiles) {
  ViewerFolder f;
  EXPECT_EQ(resolve_static(f.root, "/"), fs::canonical(f.root / "index.html"));
  EXPECT_EQ(resolve_static(f.root, "/app.js"), fs::canonical(f.root / "app.js"));
  EXPECT_EQ(resolve_static(f.root, "/node_modules/three/build/three.module.js"),
            fs::canonical(f.root / "node_modules/three/build/three.module.js"));
}

TEST(ServerStatic, RefusesTraversalHiddenFilesAndOtherPackages) {
  ViewerFolder f;
  for (const char* path :
       {"/../secret.txt", "/./index.html", "//index.html", "/app.js/", "/.hidden", "/a/../app.js",
        "/..\\secret.txt", "app.js", "", "/missing.js", "/node_modules",
        "/node_modules/puppeteer-core/package.json", "/node_modules/three/../three/build/x.js"}) {
    EXPECT_FALSE(resolve_static(f.root, path).has_value()) << path;
  }
  EXPECT_FALSE(resolve_static(f.root, std::string("/app.js\0x", 9)).has_value());
}

TEST(ServerStatic, RefusesSymlinksThatLeadOutside) {
  ViewerFolder f;
  fs::create_symlink(f.dir / "secret.txt", f.root / "link.txt");
  fs::create_directory_symlink(f.dir.path(), f.root / "up");
  fs::create_symlink(f.root / "app.js", f.root / "inside.js");
  EXPECT_FALSE(resolve_static(f.root, "/link.txt").has_value());
  EXPECT_FALSE(resolve_static(f.root, "/up/secret.txt").has_value());
  EXPECT_EQ(resolve_static(f.root, "/inside.js"), fs::canonical(f.root / "app.js"));
}

TEST(ServerStatic, ParsesAvatarIndices) {
  using dama::server::parse_avatar_index;
  using dama::server::RequestError;
  EXPECT_EQ(parse_avatar_index("", 2), 0);
  EXPECT_EQ(parse_avatar_index("1", 2), 1);
  for (const char* bad : {"-1", "x", "1.5", " 1", "99999999999"}) {
    try {
      parse_avatar_index(bad, 2);
      ADD_FAILURE() << bad;
    } catch (const RequestError& e) {
      EXPECT_EQ(e.status(), 400) << bad;
    }
  }
  try {
    parse_avatar_index("2", 2);
    ADD_FAILURE();
  } catch (const RequestError& e) {
    EXPECT_EQ(e.status(), 404);
  }
}
