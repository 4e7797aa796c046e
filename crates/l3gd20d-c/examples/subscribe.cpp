// subscribe.cpp: a C++17 subscriber of the l3gd20d daemon through the RAII
// wrapper l3gd20d.hpp, and a check of it.
//
//   c++ -std=c++17 -o subscribe-cpp subscribe.cpp $(pkg-config --cflags --libs l3gd20d)
//   ./subscribe-cpp [SERVICE_PREFIX [COUNT]]
//
// Waits for the daemon (30 s), receives COUNT headings (default 200)
// checking that the sequence numbers follow each other and the fields are in
// range, waits for the start-up calibration to end, then sets the heading
// twice (a quarter turn each way) and checks the next heading carries each.
// Exit status 0 when every check passed, 1 when one failed, 2 on bad usage.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <optional>
#include <string>
#include <thread>

#include "l3gd20d.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::chrono::milliseconds kTimeout{5000};

int failures = 0;

void check(bool ok, const std::string &what) {
    if (!ok) {
        std::cerr << "subscribe-cpp: FAIL: " << what << '\n';
        ++failures;
    }
}

double wrap(double a) {
    double w = std::fmod(a + kPi, 2.0 * kPi);
    if (w < 0) {
        w += 2.0 * kPi;
    }
    return w - kPi;
}

// Receives headings and checks each and its place in the sequence.
class Stream {
public:
    explicit Stream(l3gd20d::Client &client) : client_(client) {}

    l3gd20d::Heading next() {
        auto h = client_.receive(kTimeout);
        if (!h) {
            throw std::runtime_error("no heading within 5 s");
        }
        auto seq = std::to_string(h->sequence);
        if (last_) {
            check(h->sequence == *last_ + 1, "sequence " + seq + " after " + std::to_string(*last_));
        }
        last_ = h->sequence;
        ++received_;
        check((h->flags & ~L3GD20D_FLAGS_KNOWN) == 0, "seq " + seq + ": unknown flags");
        check(h->motion_state <= 3, "seq " + seq + ": motion_state " + std::to_string(h->motion_state));
        check(h->heading_rad >= -kPi && h->heading_rad < kPi, "seq " + seq + ": heading_rad not in [-pi, pi)");
        check(std::isfinite(h->heading_unwrapped_rad) && std::isfinite(h->yaw_rate_rad_s),
              "seq " + seq + ": non-finite heading or rate");
        check(h->heading_std_rad >= 0.0, "seq " + seq + ": negative heading_std_rad");
        return *h;
    }

    uint64_t received() const { return received_; }

private:
    l3gd20d::Client &client_;
    std::optional<uint64_t> last_;
    uint64_t received_ = 0;
};

// Sets the heading and checks that the first heading after the answer has it.
void set_and_see(l3gd20d::Client &client, Stream &stream, double target) {
    auto status = client.set_heading(target, kTimeout);
    l3gd20d::Heading h{};
    do {
        h = stream.next();
    } while (h.sequence <= status.heading_sequence);
    double off = std::fabs(wrap(h.heading_rad - target));
    check(off < 0.1, "seq " + std::to_string(h.sequence) + ": heading " + std::to_string(h.heading_rad) +
                         " rad, " + std::to_string(off) + " rad from the one set");
    std::cout << "subscribe-cpp: set heading " << target << " rad, seq " << h.sequence << " reads "
              << h.heading_rad << " rad\n";
}

}  // namespace

int main(int argc, char **argv) {
    std::string prefix = argc > 1 ? argv[1] : "l3gd20d";
    long count = argc > 2 ? std::strtol(argv[2], nullptr, 10) : 200;
    if (argc > 3 || count <= 0) {
        std::cerr << "usage: subscribe-cpp [SERVICE_PREFIX [COUNT]]\n";
        return 2;
    }
    try {
        std::optional<l3gd20d::Client> client;
        for (int i = 0; i < 300 && !client; ++i) {
            client = l3gd20d::Client::try_open(prefix);
            if (!client) {
                std::this_thread::sleep_for(std::chrono::milliseconds(100));
            }
        }
        if (!client) {
            std::cerr << "subscribe-cpp: FAIL: no daemon under " << prefix << " within 30 s\n";
            return 1;
        }
        Stream stream(*client);
        l3gd20d::Heading h{};
        for (long i = 0; i < count; ++i) {
            h = stream.next();
        }
        for (int i = 0; (h.flags & L3GD20D_FLAG_CALIBRATING) && i < 30 * 800; ++i) {
            h = stream.next();
        }
        check(!(h.flags & L3GD20D_FLAG_CALIBRATING), "still calibrating");

        auto status = client->latest_status(kTimeout);
        check(status.has_value(), "no status within 5 s");
        if (status) {
            check(status->state <= 5, "status state " + std::to_string(status->state));
            check(status->published > 0, "status counts no published heading");
            std::cout << "subscribe-cpp: published " << status->published << ", lost overrun "
                      << status->lost_overrun << " bus " << status->lost_bus << " stall "
                      << status->lost_stall << " dropped " << status->dropped << "; degraded: \""
                      << l3gd20d::degraded_text(*status) << "\"\n";
        }

        set_and_see(*client, stream, wrap(h.heading_rad + kPi / 2.0));
        set_and_see(*client, stream, wrap(h.heading_rad - kPi / 2.0));

        // Moving the handle keeps it open; the moved-from client is empty.
        l3gd20d::Client moved = std::move(*client);
        client.reset();
        auto stats = moved.sequence_stats();
        check(stats.received == stream.received(), "stats count differs");
        check(stats.gaps == 0 && stats.restarts == 0,
              "gaps " + std::to_string(stats.gaps) + ", restarts " + std::to_string(stats.restarts));
        check(moved.receive(kTimeout).has_value(), "no heading after the move");
    } catch (const l3gd20d::Error &e) {
        std::cerr << "subscribe-cpp: FAIL: " << e.what() << " (code " << e.code() << ")\n";
        return 1;
    } catch (const std::exception &e) {
        std::cerr << "subscribe-cpp: FAIL: " << e.what() << '\n';
        return 1;
    }
    std::cout << "subscribe-cpp: " << (failures ? "FAIL" : "PASS") << ": " << failures << " failed checks\n";
    return failures ? 1 : 0;
}
