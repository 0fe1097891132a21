// The Modbus request handler on its own: CRC, and that a reader never sees two frames mixed while the
// processing thread publishes. Requests go in as raw ADUs; replies come back over a socketpair, which
// is what libmodbus writes to in place of a TCP client.
#include <gtest/gtest.h>

#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <thread>

#include "io/modbus_handler.hpp"

using namespace ranged;

namespace {

struct Client {
    int fds[2] = {-1, -1};
    modbus_t* ctx = nullptr;
    Client() {
        EXPECT_EQ(socketpair(AF_UNIX, SOCK_STREAM, 0, fds), 0);
        ctx = modbus_new_tcp("127.0.0.1", 1502);
        modbus_set_socket(ctx, fds[0]);
    }
    ~Client() {
        modbus_set_socket(ctx, -1);
        modbus_free(ctx);
        close(fds[0]);
        close(fds[1]);
    }
    // Reads exactly one MBAP-framed reply.
    std::vector<uint8_t> reply() const {
        std::vector<uint8_t> out(7);
        read_exact(out.data(), 7);
        const size_t len = static_cast<size_t>((out[4] << 8) | out[5]) - 1;
        out.resize(7 + len);
        read_exact(out.data() + 7, len);
        return out;
    }
    void read_exact(uint8_t* p, size_t n) const {
        size_t got = 0;
        while (got < n) {
            const ssize_t r = ::read(fds[1], p + got, n - got);
            ASSERT_GT(r, 0);
            got += static_cast<size_t>(r);
        }
    }
};

std::array<uint8_t, 12> read_input_request(uint16_t tid, uint16_t addr, uint16_t qty) {
    return {static_cast<uint8_t>(tid >> 8), static_cast<uint8_t>(tid), 0, 0, 0, 6, 1, 0x04,
            static_cast<uint8_t>(addr >> 8), static_cast<uint8_t>(addr), static_cast<uint8_t>(qty >> 8),
            static_cast<uint8_t>(qty)};
}

}  // namespace

TEST(ModbusHandler, Crc16MatchesTheSpecExample) {
    // Read holding registers 0..9 of unit 1: the CRC on the wire is C5 CD (low byte first).
    const uint8_t req[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x0A};
    EXPECT_EQ(modbus_crc16(req, sizeof req), 0xCDC5);
}

TEST(ModbusHandler, ARequestNeverMixesTwoFrames) {
    ControlState control({});
    ModbusHandler handler(control, false, 0, 0);
    std::atomic<bool> stop{false};
    // Frame k fills every input register with k, so a reply that mixes frames has two different words,
    // and a 32-bit value made of two words (counts, frame number) would tear.
    std::thread publisher([&] {
        for (uint16_t k = 1; !stop.load(); ++k) {
            auto image = std::make_shared<RegisterImage>();
            std::fill(image->input.begin(), image->input.end(), k);
            handler.publish(std::move(image));
        }
    });
    Client client;
    int mixed = 0, changed = 0;
    uint16_t last = 0;
    // Serve requests until the publisher has replaced the image many times under them (on a loaded
    // machine the publisher may not be scheduled for a while), or 10 s have passed.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    for (uint16_t tid = 0; (tid < 3000 || changed <= 50) && std::chrono::steady_clock::now() < deadline; ++tid) {
        const uint16_t addr = static_cast<uint16_t>(tid % 14);  // every block of 125 in 0..137
        const auto req = read_input_request(tid, addr, 125);
        ASSERT_TRUE(handler.handle(client.ctx, ModbusTransport::Tcp, req.data(), req.size()));
        const auto rsp = client.reply();
        ASSERT_EQ(rsp.size(), 7u + 2 + 250);
        ASSERT_EQ(rsp[7], 0x04);
        const uint16_t first = static_cast<uint16_t>((rsp[9] << 8) | rsp[10]);
        for (size_t i = 0; i < 125; ++i)
            if (static_cast<uint16_t>((rsp[9 + 2 * i] << 8) | rsp[10 + 2 * i]) != first) ++mixed;
        if (first != last) ++changed;
        last = first;
    }
    stop = true;
    publisher.join();
    EXPECT_EQ(mixed, 0);
    EXPECT_GT(changed, 10) << "the publisher should have replaced the image while requests were served";
}
