// l3gd20d.hpp: a header-only C++17 RAII wrapper over libl3gd20d (l3gd20d.h).
//
//   l3gd20d::Client client("l3gd20d");            // throws l3gd20d::Error
//   while (auto h = client.receive(std::chrono::seconds(1)))
//       std::cout << h->heading_rad << '\n';
//
// Build: c++ -std=c++17 prog.cpp $(pkg-config --cflags --libs l3gd20d)
//
// A Client owns one handle and closes it when destroyed. It may be moved,
// not copied, and like the handle it belongs to the thread that opened it
// (see l3gd20d.h, "Threads"); the blocking rules are the C functions'.
// Failures throw l3gd20d::Error with the C code and the detailed message;
// a timeout is not a failure (an empty std::optional).
#ifndef L3GD20D_HPP
#define L3GD20D_HPP

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "l3gd20d.h"

namespace l3gd20d {

using Heading = l3gd20d_heading_v1;
using Status = l3gd20d_status_v2;
using SequenceStats = l3gd20d_sequence_stats;

/// A status's last error as text ("" when none).
inline std::string last_error(const Status &s) {
    const char *p = reinterpret_cast<const char *>(s.last_error);
    std::size_t n = 0;
    while (n < L3GD20D_LAST_ERROR_LEN && p[n] != '\0') {
        ++n;
    }
    return std::string(p, n);
}

/// A status's degraded reasons as text ("" when none; decide on the
/// L3GD20D_DEGRADED_* bits of s.degraded_reasons).
inline std::string degraded_text(const Status &s) {
    const char *p = reinterpret_cast<const char *>(s.degraded_text);
    std::size_t n = 0;
    while (n < L3GD20D_DEGRADED_TEXT_LEN && p[n] != '\0') {
        ++n;
    }
    return std::string(p, n);
}

/// Samples lost by cause, summed (overrun, bus, stall, ring, not published).
inline uint64_t lost(const Status &s) {
    return s.lost_overrun + s.lost_bus + s.lost_stall + s.dropped + s.publish_failed;
}

/// A failed call: what() is "function: detailed message", code() the C code.
class Error : public std::runtime_error {
public:
    Error(const char *function, int code)
        : std::runtime_error(std::string(function) + ": " + detail(code)), code_(code) {}

    int code() const noexcept { return code_; }

private:
    static std::string detail(int code) {
        const char *last = l3gd20d_last_error();
        if (last != nullptr && last[0] != '\0') {
            return last;
        }
        return l3gd20d_strerror(code);
    }

    int code_;
};

namespace detail {
inline uint32_t to_ms(std::chrono::milliseconds timeout) {
    auto ms = timeout.count();
    if (ms < 0) {
        return 0;
    }
    return ms > static_cast<decltype(ms)>(UINT32_MAX) ? UINT32_MAX : static_cast<uint32_t>(ms);
}

inline void check(const char *function, int rc) {
    if (rc != L3GD20D_OK) {
        throw Error(function, rc);
    }
}
}  // namespace detail

class Client {
public:
    /// Opens the services under `service_prefix` with iceoryx2's defaults;
    /// throws Error (code() == L3GD20D_ERR_NO_DAEMON when it is not running).
    explicit Client(const std::string &service_prefix = "l3gd20d") {
        detail::check("l3gd20d_open", l3gd20d_open(service_prefix.c_str(), &handle_));
    }

    /// Like the constructor, with the daemon's iceoryx2 root path and prefix
    /// (empty: iceoryx2's defaults).
    Client(const std::string &service_prefix, const std::string &iceoryx2_root_path,
           const std::string &iceoryx2_prefix) {
        detail::check("l3gd20d_open_with",
                      l3gd20d_open_with(service_prefix.c_str(),
                                        iceoryx2_root_path.empty() ? nullptr : iceoryx2_root_path.c_str(),
                                        iceoryx2_prefix.empty() ? nullptr : iceoryx2_prefix.c_str(),
                                        &handle_));
    }

    /// An open client, or std::nullopt while the daemon is not running;
    /// throws Error for any other failure.
    static std::optional<Client> try_open(const std::string &service_prefix = "l3gd20d") {
        l3gd20d_client *handle = nullptr;
        int rc = l3gd20d_open(service_prefix.c_str(), &handle);
        if (rc == L3GD20D_ERR_NO_DAEMON) {
            return std::nullopt;
        }
        detail::check("l3gd20d_open", rc);
        return Client(handle);
    }

    Client(const Client &) = delete;
    Client &operator=(const Client &) = delete;
    Client(Client &&other) noexcept : handle_(std::exchange(other.handle_, nullptr)) {}
    Client &operator=(Client &&other) noexcept {
        if (this != &other) {
            l3gd20d_close(handle_);
            handle_ = std::exchange(other.handle_, nullptr);
        }
        return *this;
    }
    ~Client() { l3gd20d_close(handle_); }

    /// The next heading, waiting up to `timeout`; std::nullopt on timeout.
    std::optional<Heading> receive(std::chrono::milliseconds timeout) {
        Heading h{};
        int rc = l3gd20d_receive(handle_, detail::to_ms(timeout), &h);
        if (rc == L3GD20D_TIMEOUT) {
            return std::nullopt;
        }
        detail::check("l3gd20d_receive", rc);
        return h;
    }

    /// The newest status, waiting up to `timeout`; std::nullopt on timeout.
    std::optional<Status> latest_status(std::chrono::milliseconds timeout) {
        Status s{};
        int rc = l3gd20d_latest_status(handle_, detail::to_ms(timeout), &s);
        if (rc == L3GD20D_TIMEOUT) {
            return std::nullopt;
        }
        detail::check("l3gd20d_latest_status", rc);
        return s;
    }

    /// Sets the heading (radians); returns the daemon's status from its answer.
    Status set_heading(double heading_rad, std::chrono::milliseconds timeout) {
        Status s{};
        detail::check("l3gd20d_set_heading",
                      l3gd20d_set_heading(handle_, heading_rad, detail::to_ms(timeout), &s));
        return s;
    }

    /// Restarts the start-up calibration; returns the daemon's status.
    Status recalibrate(std::chrono::milliseconds timeout) {
        Status s{};
        detail::check("l3gd20d_recalibrate", l3gd20d_recalibrate(handle_, detail::to_ms(timeout), &s));
        return s;
    }

    SequenceStats sequence_stats() {
        SequenceStats st{};
        detail::check("l3gd20d_sequence_stats_get", l3gd20d_sequence_stats_get(handle_, &st));
        return st;
    }

    /// The C handle, for calls this wrapper does not cover.
    l3gd20d_client *handle() noexcept { return handle_; }

private:
    explicit Client(l3gd20d_client *handle) noexcept : handle_(handle) {}

    l3gd20d_client *handle_ = nullptr;
};

}  // namespace l3gd20d

#endif  // L3GD20D_HPP
