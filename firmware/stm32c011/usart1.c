#include "regs.h"
#include "target.h"

/* Rings of 256 with uint8_t indices: wrap-around is the integer's own. One writer per index:
   RX head and TX tail are the interrupt's, RX tail and TX head the main loop's. */
static volatile uint8_t rx_ring[256];
static volatile uint8_t rx_head;
static volatile uint8_t rx_tail;
static volatile uint8_t tx_ring[256];
static volatile uint8_t tx_head;
static volatile uint8_t tx_tail;
/* Bytes the line lost or damaged (overrun, framing, noise, parity), for the main loop to count. */
static volatile uint16_t line_errors;

#define BAUD 115200u

void usart1_init(void)
{
    RCC_IOPENR |= RCC_IOPENR_GPIOBEN;
    RCC_APBENR2 |= RCC_APBENR2_USART1EN;
    /* PB6 = USART1_TX, PB7 = USART1_RX: alternate function 0 (TSSOP20 pins 20 and 1). */
    GPIO_AFRL(GPIOB_BASE) &= ~((0xFu << 24) | (0xFu << 28));
    GPIO_PUPDR(GPIOB_BASE) = (GPIO_PUPDR(GPIOB_BASE) & ~(3u << 14)) | (GPIO_PULL_UP << 14);
    GPIO_MODER(GPIOB_BASE) = (GPIO_MODER(GPIOB_BASE) & ~((3u << 12) | (3u << 14)))
                             | (GPIO_MODE_AF << 12) | (GPIO_MODE_AF << 14);

    USART1_BRR = (CLOCK_HZ + BAUD / 2u) / BAUD; /* oversampling by 16: 417 = 115108 baud, -0.08 % */
    USART1_CR1 = USART_CR1_RXNEIE | USART_CR1_TE | USART_CR1_RE | USART_CR1_UE;
    NVIC_ISER = 1u << USART1_IRQN;
}

void usart1_irq_handler(void)
{
    uint32_t isr = USART1_ISR;
    if (isr & (USART_ISR_PE | USART_ISR_FE | USART_ISR_NE | USART_ISR_ORE)) {
        /* Clear or the interrupt repeats (an overrun keeps it pending until ORECF); a damaged byte
           still goes in, the CRC rejects its frame. */
        USART1_ICR = USART_ICR_ERRORS;
        line_errors++;
    }
    if (isr & USART_ISR_RXNE) {
        uint8_t byte = (uint8_t)USART1_RDR;
        uint8_t next = (uint8_t)(rx_head + 1u);
        if (next != rx_tail) {
            rx_ring[rx_head] = byte;
            rx_head = next;
        } /* else the ring is full: the byte is lost and its frame fails the CRC */
    }
    if ((USART1_CR1 & USART_CR1_TXEIE) && (isr & USART_ISR_TXE)) {
        /* One byte per TXE: a byte written while TDR is still full would replace the one there. */
        if (tx_tail != tx_head) {
            USART1_TDR = tx_ring[tx_tail];
            tx_tail++;
        } else {
            USART1_CR1 &= ~USART_CR1_TXEIE;
        }
    }
}

size_t usart1_read(uint8_t *out, size_t cap)
{
    size_t n = 0;
    uint8_t head = rx_head;
    while (n < cap && rx_tail != head) {
        out[n++] = rx_ring[rx_tail];
        rx_tail++;
    }
    return n;
}

uint16_t usart1_take_line_errors(void)
{
    __asm volatile("cpsid i" ::: "memory"); /* the interrupt counts: read and clear as one */
    uint16_t n = line_errors;
    line_errors = 0;
    __asm volatile("cpsie i" ::: "memory");
    return n;
}

int usart1_rx_pending(void)
{
    return rx_tail != rx_head;
}

bool usart1_write(void *ctx, const uint8_t *data, size_t len)
{
    (void)ctx;
    if (len > (uint8_t)(tx_tail - tx_head - 1u)) {
        return false; /* no room for the whole frame: drop it, as a UART nobody drains would */
    }
    for (size_t i = 0; i < len; i++) {
        tx_ring[tx_head] = data[i];
        tx_head++;
    }
    /* The interrupt sends from here on; it switches TXEIE off again once the ring is empty. The
       read-modify-write runs with the interrupt masked, since the handler writes CR1 too. */
    __asm volatile("cpsid i" ::: "memory");
    USART1_CR1 |= USART_CR1_TXEIE;
    __asm volatile("cpsie i" ::: "memory");
    return true;
}
