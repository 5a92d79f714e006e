#include "dama/eval/report.h"

#include <sstream>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/labels.h"
#include "dama/io/image.h"
#include "dama/io/montage.h"

namespace fs = std::filesystem;

namespace dama::eval {
namespace {

std::string base64(const std::string& bytes) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::uint32_t b0 = static_cast<unsigned char>(bytes[i]);
    const std::uint32_t b1 = i + 1 < bytes.size() ? static_cast<unsigned char>(bytes[i + 1]) : 0;
    const std::uint32_t b2 = i + 2 < bytes.size() ? static_cast<unsigned char>(bytes[i + 2]) : 0;
    const std::uint32_t n = b0 << 16 | b1 << 8 | b2;
    out += table[n >> 18 & 63];
    out += table[n >> 12 & 63];
    out += i + 1 < bytes.size() ? table[n >> 6 & 63] : '=';
    out += i + 2 < bytes.size() ? table[n & 63] : '=';
  }
  return out;
}

// <img> of a PNG file; label masks are recoloured first (through a temporary PNG).
std::string img(const fs::path& png, const std::string& caption, bool labels = false) {
  std::string bytes;
  if (labels) {
    const fs::path tmp =
        fs::temp_directory_path() /
        ("dama_report_" + std::to_string(std::hash<std::string>{}(png.string())) + ".png");
    io::write_png(tmp, io::colorize_labels(io::read_label_png(png)));
    bytes = read_file(tmp);
    fs::remove(tmp);
  } else {
    bytes = read_file(png);
  }
  return "<figure><img src=\"data:image/png;base64," + base64(bytes) + "\"><figcaption>" + caption +
         "</figcaption></figure>";
}

std::string escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '<')
      out += "&lt;";
    else if (c == '>')
      out += "&gt;";
    else if (c == '&')
      out += "&amp;";
    else
      out += c;
  }
  return out;
}

// Markdown tables (as to_markdown writes them) → HTML tables.
std::string markdown_tables_to_html(const std::string& md) {
  std::istringstream in(md);
  std::ostringstream out;
  std::string line;
  bool open = false, header = false;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] != '|') {
      if (open) out << "</table>\n";
      open = false;
      continue;
    }
    if (line.find("---") != std::string::npos) continue;
    if (!open) {
      out << "<table>\n";
      open = header = true;
    }
    out << "<tr>";
    std::istringstream cells(line.substr(1));
    std::string cell;
    while (std::getline(cells, cell, '|')) {
      const auto b = cell.find_first_not_of(' '), e = cell.find_last_not_of(' ');
      const std::string text = b == std::string::npos ? "" : cell.substr(b, e - b + 1);
      out << (header ? "<th>" : "<td>") << escape(text) << (header ? "</th>" : "</td>");
    }
    out << "</tr>\n";
    header = false;
  }
  if (open) out << "</table>\n";
  return out.str();
}

std::string legend() {
  std::ostringstream out;
  out << "<p class=\"legend\">";
  for (int id = 1; id < kNumLabels; ++id) {
    const auto c = label_color(id);
    out << "<span style=\"background:rgb(" << int(c[0]) << "," << int(c[1]) << "," << int(c[2])
        << ")\"></span>" << label_name(id) << " ";
  }
  out << "</p>";
  return out.str();
}

}  // namespace

void write_report(const fs::path& path, const ReportContent& c) {
  std::ostringstream html;
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>" << escape(c.title)
       << "</title><style>body{font-family:sans-serif;margin:2em;max-width:1400px}"
          "figure{display:inline-block;margin:4px;text-align:center}img{width:256px;image-"
          "rendering:auto}"
          "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px "
          "8px;text-align:right}"
          ".legend span{display:inline-block;width:1em;height:1em;margin:0 4px 0 "
          "12px;vertical-align:middle}"
          "</style></head><body>\n<h1>"
       << escape(c.title) << "</h1>\n<p>" << escape(c.subject)
       << "</p>\n<h2>Metrics (test views)</h2>\n"
       << markdown_tables_to_html(to_markdown(c.metrics)) << "<h2>Stage timings</h2>\n<table><tr>";
  for (const auto& [stage, s] : c.stage_seconds) html << "<th>" << escape(stage) << "</th>";
  html << "</tr><tr>";
  for (const auto& [stage, s] : c.stage_seconds)
    html << "<td>" << static_cast<int>(s + 0.5) << " s</td>";
  html << "</tr></table>\n<h2>Test views</h2>\n" << legend() << "\n";
  for (const auto& v : c.views) {
    html << "<h3>" << escape(v.name) << "</h3>\n<div>" << img(v.truth_rgb, "ground truth")
         << img(v.rgb, "reconstruction") << img(v.truth_mask, "ground-truth labels", true)
         << img(v.labels, "rendered labels", true) << "</div>\n";
    if (!v.layers.empty()) {
      html << "<div>";
      for (const auto& [name, png] : v.layers) html << img(png, "layer " + escape(name));
      html << "</div>\n";
    }
  }
  html << "</body></html>\n";
  write_file_atomic(path, html.str());
}

}  // namespace dama::eval
