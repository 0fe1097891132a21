// The one-slot mailbox: newest-frame policy drops and counts; lossless policy never drops.
#include <gtest/gtest.h>

#include <thread>

#include "capture/mailbox.hpp"

using namespace ranged;
using namespace std::chrono_literals;

TEST(Mailbox, NewestReplacesUnreadAndCountsDrops) {
    Mailbox<int> m(MailboxPolicy::Newest);
    m.put(1);
    m.put(2);
    m.put(3);
    int v = 0;
    ASSERT_EQ(m.take(v, 10ms), TakeStatus::Item);
    EXPECT_EQ(v, 3);
    EXPECT_EQ(m.dropped(), 2u);
    EXPECT_EQ(m.take(v, 10ms), TakeStatus::Timeout);
}

TEST(Mailbox, LosslessDeliversEveryItemInOrder) {
    Mailbox<int> m(MailboxPolicy::Lossless);
    std::thread producer([&] {
        for (int i = 0; i < 1000; ++i) m.put(i);
        m.close();
    });
    int expected = 0, v = -1;
    while (m.take(v, 1000ms) == TakeStatus::Item) {
        ASSERT_EQ(v, expected);
        ++expected;
    }
    producer.join();
    EXPECT_EQ(expected, 1000);
    EXPECT_EQ(m.dropped(), 0u);
}

TEST(Mailbox, CloseWakesAWaitingConsumerAndProducer) {
    Mailbox<int> m(MailboxPolicy::Lossless);
    m.put(1);
    std::thread producer([&] { EXPECT_FALSE(m.put(2)); });  // blocks: slot full, until closed
    std::this_thread::sleep_for(20ms);
    m.close();
    producer.join();
    int v = 0;
    EXPECT_EQ(m.take(v, 10ms), TakeStatus::Item);  // what was in the slot is still delivered
    EXPECT_EQ(v, 1);
    EXPECT_EQ(m.take(v, 10ms), TakeStatus::Closed);
}

TEST(Mailbox, TakeTimesOut) {
    Mailbox<int> m(MailboxPolicy::Newest);
    int v = 0;
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_EQ(m.take(v, 30ms), TakeStatus::Timeout);
    EXPECT_GE(std::chrono::steady_clock::now() - t0, 29ms);
}
