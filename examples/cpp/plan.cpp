// Plan a path from C++ with libcurl and nlohmann/json: the README's request for
// /feature-trajectories, the first samples printed.
//
//   g++ -std=c++17 -O2 examples/cpp/plan.cpp -lcurl -o /tmp/plan
//   /tmp/plan http://127.0.0.1:8080 bench/requests/readme_features.json
//
// Set SERVOPATH_TOKEN when the server has a token (--auth-token).
#include <curl/curl.h>

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

using json = nlohmann::json;

static size_t collect(char* data, size_t size, size_t count, void* out) {
  static_cast<std::string*>(out)->append(data, size * count);
  return size * count;
}

// POST `body` to `url`; the status and the answer's JSON (a problem+json on errors).
static long post(const std::string& url, const json& body, json& answer) {
  CURL* curl = curl_easy_init();
  if (curl == nullptr) return -1;
  std::string text = body.dump(), received;
  curl_slist* headers = curl_slist_append(nullptr, "Content-Type: application/json");
  headers = curl_slist_append(headers, "Accept: application/json");
  std::string auth;
  if (const char* token = std::getenv("SERVOPATH_TOKEN")) {
    auth = std::string("Authorization: Bearer ") + token;
    headers = curl_slist_append(headers, auth.c_str());
  }
  curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
  curl_easy_setopt(curl, CURLOPT_HTTPHEADER, headers);
  curl_easy_setopt(curl, CURLOPT_POSTFIELDS, text.c_str());
  curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, collect);
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &received);
  curl_easy_setopt(curl, CURLOPT_TIMEOUT, 10L);
  long status = -1;
  if (curl_easy_perform(curl) == CURLE_OK) {
    curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &status);
    answer = json::parse(received, nullptr, false);
  }
  curl_slist_free_all(headers);
  curl_easy_cleanup(curl);
  return status;
}

int main(int argc, char** argv) {
  const std::string base = argc > 1 ? argv[1] : "http://127.0.0.1:8080";
  const std::string file = argc > 2 ? argv[2] : "bench/requests/readme_features.json";
  std::ifstream in(file);
  std::stringstream request;
  request << in.rdbuf();
  json body = json::parse(request.str(), nullptr, false);
  if (body.is_discarded()) {
    std::cerr << "cannot read " << file << "\n";
    return 2;
  }
  curl_global_init(CURL_GLOBAL_DEFAULT);
  json plan;
  long status = post(base + "/feature-trajectories", body, plan);
  curl_global_cleanup();
  if (status != 200) {
    std::cerr << "status " << status << ": "
              << (plan.is_object() ? plan.value("detail", std::string("no answer")) : "no answer")
              << "\n";
    return 1;
  }
  std::cout << "motion " << plan["motion"].get<std::string>() << ", plane "
            << plan["plane"].get<std::string>() << ", " << plan["samples"].size() << " samples\n";
  for (size_t k = 0; k < 2 && k < plan["samples"].size(); ++k) {
    const json& sample = plan["samples"][k];
    const json& point = sample["points"][0];
    const json& velocity = sample["velocities"][0];
    std::cout << "  t = " << sample["t"].get<double>() << ": s*(t) of point 0 = ["
              << point[0].get<double>() << ", " << point[1].get<double>() << "], velocity ["
              << velocity[0].get<double>() << ", " << velocity[1].get<double>() << "]\n";
  }
  // With `lines` in the request: each sample's lines as (rho, theta), x cos θ + y sin θ = ρ.
  for (size_t k = 0; k < 2 && k < plan["samples"].size(); ++k) {
    const json& sample = plan["samples"][k];
    if (!sample.contains("lines") || sample["lines"].empty()) break;
    const json& line = sample["lines"][0];
    const json& rate = sample["line_velocities"][0];
    std::cout << "  t = " << sample["t"].get<double>() << ": line 0 (rho, theta) = ["
              << line[0].get<double>() << ", " << line[1].get<double>() << "], rate ["
              << rate[0].get<double>() << ", " << rate[1].get<double>() << "]\n";
  }
  return 0;
}
