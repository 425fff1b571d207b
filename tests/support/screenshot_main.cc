// rsp_screenshot: a page in headless chromium to a PNG, once a JavaScript condition holds
// (for the README's pictures of the viewer).
//   rsp_screenshot URL OUT.png [--wait-for EXPR] [--delay-ms N] [--size W,H]
#include <CLI/CLI.hpp>
#include <chrono>
#include <iostream>
#include <thread>

#include "tests/support/headless_chromium.h"

int main(int argc, char** argv) {
  std::string url, out, wait_for = "true";
  int delay_ms = 1000;
  std::vector<int> size{1280, 760};
  CLI::App app("Takes a screenshot of a page in headless chromium.", "rsp_screenshot");
  app.add_option("url", url, "the page")->required();
  app.add_option("out", out, "the PNG to write")->required();
  app.add_option("--wait-for", wait_for, "a JavaScript expression to wait for (up to 60 s)");
  app.add_option("--delay-ms", delay_ms, "then wait this long")->capture_default_str();
  app.add_option("--size", size, "W,H of the window")->delimiter(',')->expected(2);
  CLI11_PARSE(app, argc, argv);
  rsp::testing::ScratchDir scratch("rsp_screenshot");
  rsp::testing::HeadlessChromium browser;
  std::string error;
  if (!browser.Start(scratch.path(), size[0], size[1], &error)) {
    std::cerr << "rsp_screenshot: " << error << "\n";
    return 1;
  }
  if (!browser.Navigate(url) || !browser.WaitFor(wait_for, std::chrono::seconds(60))) {
    std::cerr << "rsp_screenshot: " << url << " did not load, or " << wait_for << " never held\n";
    return 1;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
  if (!browser.Screenshot(out)) {
    std::cerr << "rsp_screenshot: cannot write " << out << "\n";
    return 1;
  }
  std::cout << out << "\n";
  return 0;
}
